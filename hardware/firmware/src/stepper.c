/* Segment queues and step timing, main-loop side.  Rules mirror
 * hardware/PROTOCOL.md and the Python emulator; the step interrupts only pop
 * precomputed 16-bit compare ticks from the rings this file fills. */
#include <math.h>
#include "board.h"
#include "config.h"
#include "fault.h"
#include "msgtable.h"
#include "stepper.h"
#include "stepper_rt.h"

#define SEG_NEG 1
#define SEG_FINAL 2
#define SEG_ADD 4
#define SEG_DIRPIN 8
#define SEG_RAMP 16               /* a stop ramp: not counted in done */

#define QSLOTS (QUEUE_CAPACITY + 1)
#define NREC 32
#define RMASK (RING - 1)
#define BARRIER() __asm__ __volatile__("" ::: "memory")
#define MAX_INTERVAL ((uint64_t)1 << 44)

struct seg {                      /* Q12 split: 32-bit ticks + 12-bit fraction */
    uint32_t ihi;
    int32_t ahi;
    uint16_t ifrac, afrac, count;
    uint8_t flags;
};

struct run {                      /* a segment's place in the step stream */
    uint32_t start;
    uint16_t count;
    uint8_t flags;
};

struct feed {
    struct seg q[QSLOTS];         /* segments not yet expanded */
    uint8_t qh, qt;
    struct seg cur;               /* the segment being expanded (cur.count = steps left) */
    uint8_t have, dirchange, running, final_pushed, dirpin;
    uint32_t next;                /* tick of cur's next step */
    uint16_t frac;
    uint32_t anchor;              /* tick of the last step pushed (or the move_start clock) */
    uint32_t last_cp;             /* tick of the last compare point pushed */
    uint32_t spacing;             /* ticks between the last two steps pushed */
    uint32_t pushed;              /* steps pushed */
    uint32_t exec;                /* steps executed (unwrapped from the interrupt's 16-bit count) */
    uint16_t exec16;
    int32_t pos;                  /* position after the folded runs */
    uint32_t done;
    struct run rec[NREC];
    uint8_t rh, rt;
};

struct axis_rt stepper_rt[NAXES];
struct axis_cfg axis_cfg[NAXES];
static struct feed feed[NAXES];

void stepper_init(void)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_cfg *c = &axis_cfg[k];
        c->steps_per_rev = 5000;
        c->transmission_micro = 10000000UL;
        c->dir_sign = 1;
        c->min_steps = -2147483647L;
        c->max_steps = 2147483647L;
        c->max_rate_hz = MAX_RATE_AXIS;
        c->max_accel = 20000000UL;
        c->min_spacing = 1;
        feed[k].dirpin = 0xFF;
    }
}

/* ------------------------------------------------------------ accounting */

static uint8_t qlen(const struct feed *f)
{
    int16_t n = (int16_t)f->qh - (int16_t)f->qt;
    return n < 0 ? n + QSLOTS : n;
}

static uint8_t nrec(const struct feed *f) { return (f->rh - f->rt) & (NREC - 1); }

static int32_t signed_count(uint8_t flags, uint32_t n)
{
    return (flags & SEG_NEG) ? -(int32_t)n : (int32_t)n;
}

/* steps popped by the interrupt, including the pending compare (interrupts disabled) */
static uint32_t popped_locked(const struct feed *f, const struct axis_rt *a)
{
    uint32_t e = f->exec + (uint16_t)(a->executed - f->exec16);
    return e + (a->mode == RT_STEP);
}

/* fold the steps the interrupt made into position and done */
static void account(uint8_t k)
{
    struct feed *f = &feed[k];
    irqstate_t s = board_irq_save();
    uint16_t e16 = stepper_rt[k].executed;
    board_irq_restore(s);
    f->exec += (uint16_t)(e16 - f->exec16);
    f->exec16 = e16;
    while (nrec(f)) {
        struct run *r = &f->rec[f->rt];
        if (f->exec - r->start < r->count)
            break;
        f->pos += signed_count(r->flags, r->count);
        if (!(r->flags & SEG_RAMP))
            f->done++;
        f->rt = (f->rt + 1) & (NREC - 1);
    }
}

int32_t stepper_position(uint8_t k)
{
    struct feed *f = &feed[k];
    account(k);
    if (!nrec(f))
        return f->pos;
    struct run *r = &f->rec[f->rt];
    uint32_t n = f->exec - r->start;
    return f->pos + (n < 0x80000000UL ? signed_count(r->flags, n) : 0);
}

/* position once every pushed step has run */
static int32_t position_after_pushed(struct feed *f)
{
    int32_t p = f->pos;
    for (uint8_t i = f->rt; i != f->rh; i = (i + 1) & (NREC - 1))
        p += signed_count(f->rec[i].flags, f->rec[i].count);
    return p;
}

uint32_t stepper_executed(uint8_t k)
{
    account(k);
    return feed[k].exec;
}

uint32_t stepper_done(uint8_t k)
{
    account(k);
    return feed[k].done;
}

uint16_t stepper_depth(uint8_t k)
{
    account(k);
    return qlen(&feed[k]) + nrec(&feed[k]);
}

uint16_t stepper_queued(uint8_t k)
{
    uint16_t d = stepper_depth(k);
    return nrec(&feed[k]) ? d - 1 : d;
}

uint8_t stepper_active(uint8_t k)
{
    const struct feed *f = &feed[k];
    const struct axis_rt *a = &stepper_rt[k];
    return a->mode != RT_IDLE || a->head != a->tail || f->have || f->qh != f->qt;
}

uint8_t stepper_moving(void)
{
    return stepper_active(0) || stepper_active(1) || stepper_active(2);
}

uint32_t stepper_late(void)
{
    irqstate_t s = board_irq_save();
    uint32_t n = (uint32_t)stepper_rt[0].late + stepper_rt[1].late + stepper_rt[2].late;
    board_irq_restore(s);
    return n;
}

void stepper_set_position(uint8_t k, int32_t p)
{
    account(k);
    feed[k].pos = p;
    axis_cfg[k].planned = p;
}

/* drop the runs (or their parts) beyond step `upto` of the stream; what is cut
 * is a stop, so the cut run does not count as done */
static void truncate_runs(struct feed *f, uint32_t upto)
{
    while (nrec(f)) {
        uint8_t last = (f->rh - 1) & (NREC - 1);
        struct run *r = &f->rec[last];
        if ((int32_t)(upto - r->start) > 0) {
            if (upto - r->start < r->count) {
                r->count = upto - r->start;
                r->flags |= SEG_RAMP;
            }
            break;
        }
        f->rh = last;
    }
    f->pushed = upto;
}

/* ------------------------------------------------------------ expansion */

static void load(struct feed *f, const struct seg *s)
{
    uint16_t g = s->ifrac + s->afrac;
    f->cur = *s;
    f->next = f->anchor + s->ihi;
    f->frac = s->ifrac;
    f->cur.ihi = s->ihi + s->ahi + (g >> 12);   /* interval of the step after `next` */
    f->cur.ifrac = g & 0xFFF;
    f->have = 1;
    f->dirchange = (f->dirpin != ((s->flags & SEG_DIRPIN) ? 1 : 0));
    struct run *r = &f->rec[f->rh];
    r->start = f->pushed;
    r->count = s->count;
    r->flags = s->flags;
    f->rh = (f->rh + 1) & (NREC - 1);
}

/* expand segments into the ring of axis k while it has room; the inner
 * loop keeps the step arithmetic in registers (it runs once per step) */
static void fill_axis(uint8_t k)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    if (!f->running)
        return;
    uint8_t h = a->head;
    uint8_t space = (a->tail - h - 1) & RMASK;
    while (space) {
        if (!f->have) {
            if (f->final_pushed || f->qh == f->qt || nrec(f) == NREC - 1)
                break;
            load(f, &f->q[f->qt]);
            f->qt = (uint8_t)(f->qt + 1) == QSLOTS ? 0 : f->qt + 1;
        }
        uint32_t t = f->next;
        if (t - f->last_cp >= FAR) {            /* a far step: intermediate compare */
            f->last_cp += WAIT_STEP;
            a->tick[h] = (uint16_t)f->last_cp;
            a->ctl[h] = CTL_WAIT;
            h = (h + 1) & RMASK;
            space--;
            continue;
        }
        uint8_t c = 0;
        if (f->dirchange) {
            f->dirpin = (f->cur.flags & SEG_DIRPIN) ? 1 : 0;
            c = CTL_DIR | (f->dirpin ? CTL_DIRLVL : 0);
            f->dirchange = 0;
        }
        a->tick[h] = (uint16_t)t;
        a->ctl[h] = c;
        h = (h + 1) & RMASK;
        space--;
        /* the rest of the segment, as long as the steps are near: in chunks
         * up to the ring's end, through pointers (this runs once per step) */
        uint32_t prev = f->anchor, ihi = f->cur.ihi;
        uint16_t frac = f->frac, ifrac = f->cur.ifrac, left = f->cur.count - 1;
        uint16_t n = 1;
        uint8_t add = f->cur.flags & SEG_ADD;
        int32_t ahi = f->cur.ahi;
        uint16_t afrac = f->cur.afrac;
        uint8_t stop = 0;
        while (left && !stop) {
            uint8_t chunk = RING - h;
            if (chunk > space)
                chunk = space;
            if (chunk > left)
                chunk = left;
            uint16_t *tp = &a->tick[h];
            uint8_t *cp = &a->ctl[h];
            uint8_t i = 0;
            /* compute the step after t; push it while there is room */
            for (;;) {
                uint16_t sfr = frac + ifrac;
                uint32_t nt = t + ihi + (sfr >> 12);
                frac = sfr & 0xFFF;
                if (add) {
                    uint16_t g = ifrac + afrac;
                    ihi += ahi + (g >> 12);
                    ifrac = g & 0xFFF;
                }
                prev = t;
                t = nt;
                if (i == chunk || nt - prev >= FAR) {
                    stop = 1;   /* t computed, not pushed */
                    break;
                }
                *tp++ = (uint16_t)nt;
                *cp++ = 0;
                i++;
                if (i == chunk && i == left)
                    break;      /* the segment's last step is pushed */
                if (i == chunk && (uint8_t)(h + i) == RING && space > i) {
                    /* the chunk ended at the ring's end: continue from 0 */
                    break;
                }
            }
            h = (h + i) & RMASK;
            space -= i;
            left -= i;
            n += i;
            if (stop || !space)
                break;
            stop = 0;
        }
        /* t is the next unpushed step (if left), prev the last pushed one */
        f->pushed += n;
        if (left) {
            f->spacing = t - prev;
            f->anchor = f->last_cp = prev;
            f->next = t;
            f->frac = frac;
            f->cur.ihi = ihi;
            f->cur.ifrac = ifrac;
            f->cur.count = left;
        } else {
            f->spacing = t - prev;
            f->anchor = f->last_cp = t;
            f->have = 0;
            f->final_pushed = f->cur.flags & SEG_FINAL;
        }
        BARRIER();
        a->head = h;
    }
    BARRIER();
    a->head = h;
}

/* refill the rings that are below half full (cheap when none is) */
void stepper_fill_low(void)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_rt *a = &stepper_rt[k];
        if (((a->tail - a->head - 1) & RMASK) >= RING / 2)
            fill_axis(k);
    }
}

void stepper_fill(void)
{
    for (uint8_t k = 0; k < NAXES; k++)
        fill_axis(k);
}

/* ------------------------------------------------------------ queueing */

void stepper_arm(uint32_t clock)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_cfg *c = &axis_cfg[k];
        struct feed *f = &feed[k];
        c->armed = 1;
        c->tail_tick = clock;
        c->tail_is_step = 0;
        c->stopping = 0;
        f->anchor = clock;
        f->final_pushed = 0;
        f->dirpin = 0xFF;
    }
}

uint8_t stepper_segment_valid(uint64_t count, uint64_t interval, int64_t add)
{
    if (count < 1 || count > MAX_COUNT)
        return 0;
    if (interval == 0 || interval >= MAX_INTERVAL)
        return 0;
    if (add <= -(1LL << 31) || add >= (1LL << 31))
        return 0;
    int64_t last = (int64_t)interval + (int64_t)(count - 1) * add;
    return last > 0 && last < (int64_t)MAX_INTERVAL;
}

/* every gap between consecutive steps of the segment is >= S ticks (exact) */
static uint8_t gaps_ok(uint16_t count, uint64_t interval, int64_t add, uint32_t S)
{
    if (count < 2)
        return 1;
    int64_t i2 = (int64_t)interval + add;
    int64_t il = (int64_t)interval + (int64_t)(count - 1) * add;
    int64_t imin = i2 < il ? i2 : il;
    int64_t s12 = (int64_t)S << 12;
    if (imin >= s12)
        return 1;               /* every gap >= floor(I_m / 4096) >= S */
    if (imin < s12 - 4096)
        return 0;               /* the gap at the smallest interval is < S */
    /* within a tick of the limit: walk the fractions exactly */
    uint32_t ihi = interval >> 12, ahi = (uint32_t)(add >> 12);
    uint16_t ifrac = interval & 0xFFF, afrac = add & 0xFFF;
    uint16_t frac = ifrac;      /* fraction of acc after the first step */
    for (uint16_t m = 2; m <= count; m++) {
        uint16_t g = ifrac + afrac;
        ihi += ahi + (g >> 12);
        ifrac = g & 0xFFF;
        uint16_t f = frac + ifrac;
        if (ihi + (f >> 12) < S)
            return 0;
        frac = f & 0xFFF;
        if (!(m & 127))
            stepper_fill();
    }
    return 1;
}

static void split(struct seg *s, uint64_t interval, int64_t add)
{
    s->ihi = interval >> 12;
    s->ifrac = interval & 0xFFF;
    s->ahi = (int32_t)(add >> 12);
    s->afrac = add & 0xFFF;
    if (add)
        s->flags |= SEG_ADD;
}

static void qpush(struct feed *f, const struct seg *s)
{
    f->q[f->qh] = *s;
    f->qh = (uint8_t)(f->qh + 1) == QSLOTS ? 0 : f->qh + 1;
}

/* start an idle axis on its queue (its first step is START_MARGIN ahead) */
static void kick(uint8_t k)
{
    struct feed *f = &feed[k];
    f->running = 1;
    f->last_cp = board_clock();     /* waits count from here: the first compare is < FAR ahead */
    fill_axis(k);
    irqstate_t st = board_irq_save();
    if (fault_inhibit()) {      /* the estop input went down meanwhile */
        stepper_rt[k].head = stepper_rt[k].tail;
        f->running = 0;
    } else {
        board_step_start(k);
    }
    board_irq_restore(st);
}

uint8_t stepper_segment(uint8_t k, uint8_t neg, uint8_t final, uint16_t count,
                        uint64_t interval, int64_t add, uint32_t now)
{
    struct axis_cfg *c = &axis_cfg[k];
    struct feed *f = &feed[k];
    if (!stepper_segment_valid(count, interval, add))
        return FAULT_BAD_SEGMENT;
    uint32_t first_gap = interval >> 12;
    if ((c->tail_is_step && first_gap < c->min_spacing) || !gaps_ok(count, interval, add, c->min_spacing))
        return FAULT_STEP_RATE;
    int64_t end = (int64_t)c->planned + (neg ? -(int64_t)count : (int64_t)count);
    if (end < c->min_steps || end > c->max_steps)
        return FAULT_POSITION_LIMIT;
    struct seg s;
    s.count = count;
    s.flags = (neg ? SEG_NEG : 0) | (final ? SEG_FINAL : 0) |
              (((neg ? 1 : 0) ^ (c->dir_sign < 0 ? 1 : 0)) ? SEG_DIRPIN : 0);
    split(&s, interval, add);
    int64_t total = (int64_t)count * (int64_t)interval + add * (int64_t)((uint32_t)count * (count - 1) / 2);
    uint32_t anchor = c->tail_tick;
    if (!stepper_active(k)) {
        /* the frame's `now` may be a few ms old by this segment: check against the clock */
        if ((int32_t)(anchor + first_gap - board_clock()) < (int32_t)START_MARGIN_TICKS)
            return FAULT_LATE_SEGMENT;
        f->anchor = anchor;
        qpush(f, &s);
        kick(k);
    } else {
        qpush(f, &s);
        fill_axis(k);
    }
    c->planned = (int32_t)end;
    c->tail_tick = anchor + (uint32_t)(total >> 12);
    c->tail_is_step = 1;
    if (final)
        c->armed = 0;
    return 0;
}

/* ------------------------------------------------------------ stopping */

#define RAMP_PIECES 4

/* tick (after the last kept step) of ramp step j: constant deceleration acc from v */
static float ramp_tau(float v, float acc, float j)
{
    float d = v * v - 2.0f * acc * j;
    return (float)BOARD_CLOCK_HZ * (v - sqrtf(d > 0 ? d : 0)) / acc;
}

/* Q12 segment of c steps spanning d ticks, intervals growing linearly from i0 to il */
static void ramp_piece(struct seg *s, uint16_t c, float i0, float il, float d, uint32_t S)
{
    float add = c > 1 ? (il - i0) / (float)(c - 1) : 0.0f;
    float first = (d - add * (float)c * (float)(c - 1) * 0.5f) / (float)c;
    float lo = (float)S + 1.0f;
    if (first < lo || first + add * (float)(c - 1) < lo || add * 4096.0f > 2.0e9f) {
        add = 0.0f;             /* fall back to an even spacing of the span */
        first = d / (float)c > lo ? d / (float)c : lo;
    }
    s->count = c;
    s->flags = SEG_RAMP;
    split(s, (uint64_t)(first * 4096.0f), (int64_t)(add * 4096.0f));
}

/* clear the expansion and the ring of axis k (interrupts disabled) */
static void drop_pending(struct feed *f, struct axis_rt *a)
{

    a->head = a->tail;
    f->qh = f->qt;
    f->have = 0;
}

/* ramp-down of one axis: the step already in the compare unit, then about
 * v^2 / (2 max_accel) more within the limits */
static void decelerate_axis(uint8_t k)
{
    struct axis_cfg *c = &axis_cfg[k];
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    c->armed = 0;
    struct seg ramp[RAMP_PIECES];
    uint8_t np = 0;
    if (a->mode == RT_STEP) {
        float v = (float)BOARD_CLOCK_HZ / (float)(f->spacing ? f->spacing : 1);
        if (v > (float)c->max_rate_hz)
            v = (float)c->max_rate_hz;
        float acc = (float)c->max_accel;
        float nf = floorf(v * v / (2.0f * acc));
        uint16_t n = nf > 60000.0f ? 60000 : (uint16_t)nf;
        if (n >= 2) {
            uint16_t N = n - 1, K = N < RAMP_PIECES ? N : RAMP_PIECES, j0 = 0;
            float t0 = 0.0f;
            for (uint8_t p = 0; p < K; p++) {
                uint16_t j1 = (uint16_t)((uint32_t)N * (p + 1) / K);
                float t1 = ramp_tau(v, acc, j1);
                float i0 = ramp_tau(v, acc, j0 + 1) - t0;
                float il = t1 - ramp_tau(v, acc, j1 - 1);
                ramp_piece(&ramp[np++], j1 - j0, i0, il, t1 - t0, c->min_spacing);
                j0 = j1;
                t0 = t1;
                stepper_fill();
            }
        }
    }
    /* keep the compare already programmed and a few ring entries after it,
     * so that the interrupt still has steps while the ramp is queued behind
     * them (an emptied ring would stop the axis: an underrun) */
    irqstate_t st = board_irq_save();
    uint8_t mode = a->mode;
    uint8_t keep = 0;
    uint16_t tk = a->tick[(a->tail - 1) & RMASK];
    if (mode == RT_STEP) {
        uint8_t avail = (a->head - a->tail) & RMASK;
        for (uint8_t i = a->tail; keep < avail && keep < 24; i = (i + 1) & RMASK) {
            if (a->ctl[i] & CTL_WAIT)
                break;
            tk = a->tick[i];
            keep++;
        }
    }
    if (mode == RT_WAIT)
        board_step_cancel(k);
    a->head = (a->tail + keep) & RMASK;
    f->qh = f->qt;
    f->have = 0;
    uint32_t upto = popped_locked(f, a) + keep;   /* with the programmed step, if any */
    board_irq_restore(st);
    truncate_runs(f, upto);
    if (mode != RT_STEP) {      /* stopped, or the next step is far away: stop now */
        f->final_pushed = 1;
        c->planned = position_after_pushed(f);
        return;
    }
    /* then ramp from the last kept step */
    uint32_t now = board_clock();
    uint32_t ts = now + (int16_t)(tk - (uint16_t)now);
    f->anchor = f->last_cp = ts;
    f->final_pushed = 0;
    int32_t p1 = position_after_pushed(f);
    uint8_t neg = f->dirpin ^ (c->dir_sign < 0 ? 1 : 0);
    int64_t room = neg ? (int64_t)p1 - c->min_steps : (int64_t)c->max_steps - p1;
    uint16_t total = 0;
    for (uint8_t p = 0; p < np && room > 0; p++) {
        struct seg *s = &ramp[p];
        if ((int64_t)s->count > room)
            s->count = room;
        room -= s->count;
        total += s->count;
        s->flags |= (neg ? SEG_NEG : 0) | (f->dirpin ? SEG_DIRPIN : 0);
        if (p == np - 1 || room == 0)
            s->flags |= SEG_FINAL;
        qpush(f, s);
    }
    if (!total)
        f->final_pushed = 1;
    c->stopping = 1;
    c->planned = p1 + (neg ? -(int32_t)total : (int32_t)total);
    fill_axis(k);
}

void stepper_decelerate(void)
{
    for (uint8_t k = 0; k < NAXES; k++)
        decelerate_axis(k);
}

void stepper_halt(void)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct feed *f = &feed[k];
        struct axis_rt *a = &stepper_rt[k];
        irqstate_t st = board_irq_save();
        uint8_t pending = board_step_cancel(k);  /* 1: a pulse rose, its interrupt counts it */
        drop_pending(f, a);
        uint32_t upto = f->exec + (uint16_t)(a->executed - f->exec16) + pending;
        board_irq_restore(st);
        truncate_runs(f, upto);
        f->final_pushed = 1;
        axis_cfg[k].armed = 0;
        axis_cfg[k].planned = position_after_pushed(f);
    }
}

uint8_t stepper_any_stopping(void)
{
    return axis_cfg[0].stopping || axis_cfg[1].stopping || axis_cfg[2].stopping;
}

uint8_t stepper_stopping_active(void)
{
    for (uint8_t k = 0; k < NAXES; k++)
        if (axis_cfg[k].stopping && stepper_active(k))
            return 1;
    return 0;
}

void stepper_poll(void)
{

    for (uint8_t k = 0; k < NAXES; k++) {
        struct feed *f = &feed[k];
        struct axis_rt *a = &stepper_rt[k];
        irqstate_t st = board_irq_save();
        uint8_t ev = a->event;
        a->event = 0;
        board_irq_restore(st);
        account(k);
        if (ev & EV_EMPTY) {
            f->running = 0;
            uint8_t starved = f->have || f->qh != f->qt || a->head != a->tail;
            if (starved || (!f->final_pushed && !axis_cfg[k].stopping)) {
                st = board_irq_save();
                drop_pending(f, a);
                board_irq_restore(st);
                truncate_runs(f, f->exec);
                axis_cfg[k].planned = position_after_pushed(f);
                fault_raise(FAULT_UNDERRUN, k, f->anchor);
            } else {
                axis_cfg[k].armed = 0;
                axis_cfg[k].stopping = 0;
            }
        }
        /* refill when the ring is below half (fewer, longer fills) */
        if (((a->tail - a->head - 1) & RMASK) >= RING / 2)
            fill_axis(k);
    }
}
