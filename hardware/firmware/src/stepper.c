/* Segment queues, main-loop side: range/rate/limit checks, queueing the
 * segments into the ring the step interrupt runs (stepper_rt.h),
 * position/done accounting, arming and stopping.  Rules mirror
 * hardware/PROTOCOL.md and the Python emulator. */
#include <math.h>
#include "board.h"
#include "config.h"
#include "fault.h"
#include "msgtable.h"
#include "stepper.h"
#include "stepper_rt.h"

#define MAX_INTERVAL ((uint64_t)1 << 44)

struct feed {
    uint8_t fold;                 /* oldest slot not yet folded into pos/done */
    uint8_t final_pushed, started;
    uint32_t pushed;              /* steps queued since power-up: the next segment's start */
    uint32_t exec;                /* steps executed (stream index), as of the last account() */
    int32_t pos;                  /* position after the folded segments */
    uint32_t done;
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
        stepper_rt[k].dirpin = 0xFF;
        rt_set_next(&stepper_rt[k], 0);
    }
}

/* ------------------------------------------------------------ accounting */

static uint8_t span(uint8_t from, uint8_t to)
{
    int16_t n = (int16_t)to - (int16_t)from;
    return n < 0 ? n + SLOTS : n;
}

static int32_t signed_count(uint8_t flags, uint32_t n)
{
    return (flags & SEG_NEG) ? -(int32_t)n : (int32_t)n;
}

/* steps executed: the running segment's start + count - left, less the
 * programmed edge while it has not risen.  Only the snapshot needs the
 * interrupts off (the slots change only here, in the main loop): the board
 * takes it in a few cycles (a long interrupts-off section here delays the
 * step interrupts). */
static uint32_t exec_now(uint8_t k, uint8_t *pending)
{
    const struct axis_rt *a = &stepper_rt[k];
    uint16_t left;
    uint8_t next;
    uint8_t pend = board_step_snapshot(k, &left, &next);
    const struct seg *s = &a->q[next == 0 ? SLOTS - 1 : next - 1];
    *pending = pend;
    return s->start + s->count - left - pend;
}

/* fold the steps the interrupt made into position and done; returns 1 when
 * the programmed edge had not risen yet (at the snapshot) */
static uint8_t account(uint8_t k)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    uint8_t pend;
    f->exec = exec_now(k, &pend);
    uint8_t head = a->head;
    while (f->fold != head) {
        const struct seg *q = &a->q[f->fold];
        if (f->exec - q->start < q->count)
            break;
        f->pos += signed_count(q->flags, q->count);
        if (!(q->flags & SEG_RAMP))
            f->done++;
        f->fold = slot_next(f->fold);
    }
    return pend;
}

int32_t stepper_position(uint8_t k)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    account(k);
    if (f->fold == a->head)
        return f->pos;
    const struct seg *q = &a->q[f->fold];
    uint32_t n = f->exec - q->start;
    return f->pos + (n < 0x80000000UL ? signed_count(q->flags, n) : 0);
}

/* position once every queued step has run */
static int32_t position_after_pushed(uint8_t k)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    int32_t p = f->pos;
    for (uint8_t i = f->fold; i != a->head; i = slot_next(i))
        p += signed_count(a->q[i].flags, a->q[i].count);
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
    return span(feed[k].fold, stepper_rt[k].head);
}

uint16_t stepper_queued(uint8_t k)
{
    account(k);
    uint16_t left;
    uint8_t next;               /* a staged segment counts as queued (as before it runs) */
    board_step_snapshot(k, &left, &next);
    return span(next, stepper_rt[k].head);
}

uint8_t stepper_active(uint8_t k)
{
    const struct axis_rt *a = &stepper_rt[k];
    return a->mode != RT_IDLE || a->next != a->head;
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

/* drop the segments (or their parts) beyond step `upto` of the stream; a
 * segment cut short is a stop and does not count as done.  The interrupt
 * must not reach them: called after board_step_cut/cancel, interrupts off */
static void truncate_runs(uint8_t k, uint32_t upto)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    while (f->fold != a->head) {
        uint8_t last = a->head == 0 ? SLOTS - 1 : a->head - 1;
        struct seg *q = &a->q[last];
        if ((int32_t)(upto - q->start) > 0) {
            if (upto - q->start < q->count) {
                q->count = upto - q->start;
                q->flags |= SEG_RAMP;
            }
            break;
        }
        a->head = last;
        if (a->next == a->head + 1 || (a->next == 0 && last == SLOTS - 1))
            rt_set_next(a, last);   /* a segment taken but not started */
    }
    f->pushed = upto;
}

/* ------------------------------------------------------------ queueing */

void stepper_arm(uint32_t clock)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_cfg *c = &axis_cfg[k];
        c->armed = 1;
        c->tail_tick = clock;
        c->tail_is_step = 0;
        c->stopping = 0;
        feed[k].final_pushed = 0;
        feed[k].started = 0;
        stepper_rt[k].dirpin = 0xFF;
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
    }
    return 1;
}


/* a segment in the interrupt's form (Q12 -> Q16); fast when every interval
 * is below FAST_MAX ticks */
static void make_seg(struct seg *s, uint64_t interval, int64_t add)
{
    int64_t last = (int64_t)interval + (int64_t)(s->count - 1) * add;
    int64_t hi = last > (int64_t)interval ? last : (int64_t)interval;
    uint64_t I = interval << 4;
    int64_t A = add * 16;
    s->iv = (uint32_t)I;
    s->ivh = (uint16_t)(I >> 32);
    s->add = (int32_t)(uint32_t)A;
    s->addh = (int8_t)(A >> 32);
    if (hi >= ((int64_t)FAST_MAX << 12))
        s->flags |= SEG_SLOW;
    if (add == 0)
        s->flags |= SEG_CONST;
}

/* queue s on axis k (the caller checked there is room) */
static void qpush(uint8_t k, struct seg *s)
{
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    uint8_t h = a->head;
    s->start = f->pushed;
    f->pushed += s->count;
    a->q[h] = *s;
    irqstate_t st = board_irq_save();
    if (!fault_inhibit())       /* the estop input dropped the queue meanwhile: keep it dropped */
        a->head = slot_next(h);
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
    make_seg(&s, interval, add);
    int64_t total = (int64_t)count * (int64_t)interval + add * (int64_t)((uint32_t)count * (count - 1) / 2);
    uint32_t anchor = c->tail_tick;
    account(k);
    if (!stepper_active(k)) {
        if (fault_inhibit())    /* the estop input stopped it (latched at the next poll) */
            return FAULT_ESTOP;
        if (f->started)         /* it ran dry before this segment came */
            return FAULT_UNDERRUN;
        /* the frame's `now` may be a few ms old by this segment: check against the clock */
        if ((int32_t)(anchor + first_gap - board_clock()) < (int32_t)START_MARGIN_TICKS)
            return FAULT_LATE_SEGMENT;
        qpush(k, &s);
        irqstate_t st = board_irq_save();
        if (!fault_inhibit()) {
            board_step_start(k, anchor);
            f->started = 1;
        }
        board_irq_restore(st);
    } else {
        qpush(k, &s);
    }
    if (final)
        f->final_pushed = 1;
    c->planned = (int32_t)end;
    c->tail_tick = anchor + (uint32_t)(total >> 12);
    c->tail_is_step = 1;
    if (final)
        c->armed = 0;
    return 0;
}

/* ------------------------------------------------------------ stopping */

#define RAMP_PIECES 12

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
    make_seg(s, (uint64_t)(first * 4096.0f), (int64_t)(add * 4096.0f));
}

/* ramp-down of one axis: the step already in the compare unit, then about
 * v^2 / (2 max_accel) more within the limits, queued behind it */
static void decelerate_axis(uint8_t k)
{
    struct axis_cfg *c = &axis_cfg[k];
    struct feed *f = &feed[k];
    struct axis_rt *a = &stepper_rt[k];
    c->armed = 0;
    irqstate_t st = board_irq_save();
    uint8_t mode = a->mode;
    uint32_t iv = rt_run(a)->iv;
    uint16_t ivh = a->ivh;
    uint8_t slow = a->slow;
    board_irq_restore(st);
    struct seg ramp[RAMP_PIECES];
    uint8_t np = 0;
    if (mode == RT_STEP) {      /* the ramp (float math, interrupts on: the steps go on meanwhile) */
        float spacing = (slow && ivh) ? 1e9f : (float)(iv >> 16);
        float v = (float)BOARD_CLOCK_HZ / (spacing >= 1.0f ? spacing : 1.0f);
        if (v > (float)c->max_rate_hz)
            v = (float)c->max_rate_hz;
        float acc = (float)c->max_accel;
        float nf = floorf(v * v / (2.0f * acc));
        uint16_t n = nf > 60000.0f ? 60000 : (uint16_t)nf;
        if (n >= 1) {
            /* pieces halving the steps still to go (n/2, n/4, ... 1): the
             * intervals grow as 1/sqrt(steps to go), so within each piece a
             * linear change fits them to a few %, up to the last steps */
            uint16_t N = n, j0 = 0, m = n;      /* n steps: at rest within sqrt(2a) */
            float t0 = 0.0f;
            while (j0 < N && np < RAMP_PIECES) {
                m /= 2;
                uint16_t j1 = n - m;
                if (j1 <= j0)
                    j1 = j0 + 1;
                if (j1 > N || np == RAMP_PIECES - 1)
                    j1 = N;
                float t1 = ramp_tau(v, acc, j1);
                float i0 = ramp_tau(v, acc, j0 + 1) - t0;
                float il = t1 - ramp_tau(v, acc, j1 - 1);
                ramp_piece(&ramp[np++], j1 - j0, i0, il, t1 - t0, c->min_spacing);
                j0 = j1;
                t0 = t1;
            }
        }
    }
    /* cut and queue the ramp with the interrupts off: the step programmed
     * now is the last of the old motion, the ramp's first step follows it */
    st = board_irq_save();
    mode = a->mode;
    uint8_t pend = account(k);
    uint32_t upto = f->exec;
    if (mode == RT_STEP) {
        upto += pend;           /* the programmed step stays (risen or not): the ramp follows it */
        a->head = a->next;
        board_step_cut(k);
        truncate_runs(k, upto);
    } else {
        board_step_cancel(k);
        account(k);
        a->head = a->next;
        truncate_runs(k, f->exec);
        rt_run(a)->left = 0;
    }
    int32_t p1 = position_after_pushed(k);
    uint16_t total = 0;
    uint8_t nq = 0;
    if (mode == RT_STEP) {
        uint8_t neg = (a->dirpin ? 1 : 0) ^ (c->dir_sign < 0 ? 1 : 0);
        int64_t room = neg ? (int64_t)p1 - c->min_steps : (int64_t)c->max_steps - p1;
        for (uint8_t p = 0; p < np && room > 0; p++, nq++) {
            struct seg *s = &ramp[p];
            if ((int64_t)s->count > room)
                s->count = room;
            room -= s->count;
            total += s->count;
            s->flags |= (neg ? SEG_NEG : 0) | (a->dirpin ? SEG_DIRPIN : 0);
            if (p == np - 1 || room == 0)
                s->flags |= SEG_FINAL;
        }
        if (nq)
            qpush(k, &ramp[0]);  /* the first piece (half the ramp) before the programmed step rises */
        c->planned = p1 + (neg ? -(int32_t)total : (int32_t)total);
    } else {
        c->planned = p1;
    }
    f->final_pushed = 1;
    c->stopping = mode == RT_STEP;
    board_irq_restore(st);
    for (uint8_t p = 1; p < nq; p++)    /* the rest with the interrupts on: the other axes keep time */
        qpush(k, &ramp[p]);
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
        irqstate_t st = board_irq_save();
        board_step_cancel(k);   /* a pulse that rose is counted; its interrupt ends it */
        account(k);
        stepper_rt[k].head = stepper_rt[k].next;
        truncate_runs(k, f->exec);
        rt_run(&stepper_rt[k])->left = 0;
        f->final_pushed = 1;
        axis_cfg[k].armed = 0;
        axis_cfg[k].planned = position_after_pushed(k);
        board_irq_restore(st);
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
        if (!(ev & EV_EMPTY))
            continue;
        uint8_t starved = a->next != a->head;
        if (starved || (!f->final_pushed && !axis_cfg[k].stopping)) {
            st = board_irq_save();
            a->head = a->next;
            account(k);
            truncate_runs(k, f->exec);
            axis_cfg[k].planned = position_after_pushed(k);
            board_irq_restore(st);
            fault_raise(FAULT_UNDERRUN, k, board_clock());
        } else {
            axis_cfg[k].armed = 0;
            axis_cfg[k].stopping = 0;
        }
    }
}
