/* Segment queues and step timing: checks, queueing, arming, stopping.
 * The interrupt executes the queues (stepper_rt.h); this file is the main
 * loop's side.  Rules mirror hardware/PROTOCOL.md and the Python emulator. */
#include <math.h>
#include "board.h"
#include "config.h"
#include "fault.h"
#include "msgtable.h"
#include "stepper.h"
#include "stepper_rt.h"

struct axis_rt stepper_rt[NAXES];
struct axis_cfg axis_cfg[NAXES];

#define BARRIER() __asm__ __volatile__("" ::: "memory")
#define MAX_INTERVAL ((uint64_t)1 << 44)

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
    }
}

static uint8_t qlen(const struct axis_rt *a)
{
    int16_t n = (int16_t)a->qhead - (int16_t)a->qtail;
    return n < 0 ? n + QSLOTS : n;
}

uint8_t stepper_active(uint8_t k)
{
    const struct axis_rt *a = &stepper_rt[k];
    return a->mode != RT_IDLE || a->qhead != a->qtail;
}

uint8_t stepper_moving(void)
{
    return stepper_active(0) || stepper_active(1) || stepper_active(2);
}

int32_t stepper_position(uint8_t k)
{
    struct axis_rt *a = &stepper_rt[k];
    irqstate_t s = board_irq_save();
    uint16_t n = a->cnt - a->left;
    int32_t p = a->base + ((a->flags & SEG_NEG) ? -(int32_t)n : (int32_t)n);
    board_irq_restore(s);
    return p;
}

uint32_t stepper_executed(uint8_t k)
{
    struct axis_rt *a = &stepper_rt[k];
    irqstate_t s = board_irq_save();
    uint32_t e = a->exec_base + (uint16_t)(a->cnt - a->left);
    board_irq_restore(s);
    return e;
}

uint32_t stepper_done(uint8_t k)
{
    irqstate_t s = board_irq_save();
    uint32_t d = stepper_rt[k].done;
    board_irq_restore(s);
    return d;
}

uint16_t stepper_queued(uint8_t k)
{
    irqstate_t s = board_irq_save();
    uint16_t n = qlen(&stepper_rt[k]);
    board_irq_restore(s);
    return n;
}

uint16_t stepper_depth(uint8_t k)
{
    irqstate_t s = board_irq_save();
    uint16_t n = qlen(&stepper_rt[k]) + (stepper_rt[k].mode != RT_IDLE);
    board_irq_restore(s);
    return n;
}

uint32_t stepper_late(void)
{
    irqstate_t s = board_irq_save();
    uint32_t n = stepper_rt[0].late + stepper_rt[1].late + stepper_rt[2].late;
    board_irq_restore(s);
    return n;
}

void stepper_set_position(uint8_t k, int32_t p)
{
    irqstate_t s = board_irq_save();
    stepper_rt[k].base = p;
    stepper_rt[k].cnt = stepper_rt[k].left = 0;
    board_irq_restore(s);
    axis_cfg[k].planned = p;
}

void stepper_arm(uint32_t clock)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_cfg *c = &axis_cfg[k];
        c->armed = 1;
        c->tail_tick = clock;
        c->tail_is_step = 0;
        c->stopping = 0;
        stepper_rt[k].stopping = 0;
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

static void split(struct seg *s, uint64_t interval, int64_t add)
{
    s->ihi = interval >> 12;
    s->ifrac = interval & 0xFFF;
    s->ahi = (int32_t)(add >> 12);
    s->afrac = add & 0xFFF;
    if (add)
        s->flags |= SEG_ADD;
}

static uint8_t dirpin(uint8_t k, uint8_t neg)
{
    return (neg ? 1 : 0) ^ (axis_cfg[k].dir_sign < 0 ? 1 : 0);
}

static void push(struct axis_rt *a, const struct seg *s)
{
    uint8_t h = a->qhead;
    a->q[h] = *s;
    BARRIER();
    a->qhead = (uint8_t)(h + 1) == QSLOTS ? 0 : h + 1;
}

uint8_t stepper_segment(uint8_t k, uint8_t neg, uint8_t final, uint16_t count,
                        uint64_t interval, int64_t add, uint32_t now)
{
    struct axis_cfg *c = &axis_cfg[k];
    struct axis_rt *a = &stepper_rt[k];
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
    s.flags = (neg ? SEG_NEG : 0) | (final ? SEG_FINAL : 0) | (dirpin(k, neg) ? SEG_DIRPIN : 0);
    split(&s, interval, add);
    int64_t total = (int64_t)count * (int64_t)interval + add * (int64_t)((uint32_t)count * (count - 1) / 2);
    uint32_t anchor = c->tail_tick;
    irqstate_t st = board_irq_save();
    if (!stepper_active(k)) {
        uint32_t first = anchor + first_gap;
        if ((int32_t)(first - now) < (int32_t)START_MARGIN_TICKS) {
            board_irq_restore(st);
            return FAULT_LATE_SEGMENT;
        }
        if (!fault_inhibit()) {
            a->stopping = 0;
            a->halt = 0;
            stepper_rt_load(a, &s, anchor);
            board_step_start(k);
        }
    } else {
        push(a, &s);
    }
    board_irq_restore(st);
    c->planned = (int32_t)end;
    c->tail_tick = anchor + (uint32_t)(total >> 12);
    c->tail_is_step = 1;
    if (final)
        c->armed = 0;
    return 0;
}

/* ------------------------------------------------------------ stopping */

#define RAMP_PIECES 4

/* tick (after the scheduled step) of ramp step j: constant deceleration a from v */
static float ramp_tau(float v, float acc, float j)
{
    float d = v * v - 2.0f * acc * j;
    return (float)BOARD_CLOCK_HZ * (v - sqrtf(d > 0 ? d : 0)) / acc;
}

/* Q12 segment of c steps whose intervals grow linearly from i0 over a span d (ticks) */
static void ramp_piece(struct seg *s, uint16_t c, float i0, float il, float d, uint32_t S)
{
    float add = c > 1 ? (il - i0) / (float)(c - 1) : 0.0f;
    float first = (d - add * (float)c * (float)(c - 1) * 0.5f) / (float)c;
    float lo = (float)S;
    if (first < lo || first + add * (float)(c - 1) < lo || add * 4096.0f > 2.0e9f) {
        add = 0.0f;             /* fall back to an even spacing of the span */
        first = d / (float)c > lo ? d / (float)c : lo;
    }
    s->count = c;
    s->flags = 0;
    split(s, (uint64_t)(first * 4096.0f), (int64_t)(add * 4096.0f));
}

/* ramp-down of one axis: the scheduled step, then n - 1 more within the limits */
static void decelerate_axis(uint8_t k)
{
    struct axis_cfg *c = &axis_cfg[k];
    struct axis_rt *a = &stepper_rt[k];
    c->armed = 0;
    irqstate_t st = board_irq_save();
    uint8_t mode = a->mode;
    uint32_t spacing = a->ihi ? a->ihi : 1;
    board_irq_restore(st);
    struct seg ramp[RAMP_PIECES];
    uint8_t np = 0;
    uint16_t total = 0;
    if (mode == RT_STEP) {
        float v = (float)BOARD_CLOCK_HZ / (float)spacing;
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
            }
        }
    }
    st = board_irq_save();
    a->qhead = a->qtail;        /* queue dropped */
    if (a->mode == RT_IDLE) {
        board_irq_restore(st);
        c->planned = stepper_position(k);
        return;
    }
    if (a->mode == RT_WAIT) {   /* next step far away: stop now */
        board_step_cancel(k);
        board_irq_restore(st);
        c->planned = stepper_position(k);
        return;
    }
    /* keep the step already programmed in the timer, then ramp */
    uint8_t neg = a->flags & SEG_NEG;
    a->cnt = a->cnt - a->left + 1;
    a->left = 1;
    a->stopping = 1;
    uint16_t n1 = a->cnt - a->left;
    int32_t p1 = a->base + (neg ? -(int32_t)n1 : (int32_t)n1) + (neg ? -1 : 1);
    int32_t room = neg ? (int32_t)((int64_t)p1 - c->min_steps) : (int32_t)((int64_t)c->max_steps - p1);
    uint8_t pinflags = a->flags & (SEG_NEG | SEG_DIRPIN);
    for (uint8_t p = 0; p < np && room > 0; p++) {
        struct seg *s = &ramp[p];
        if ((int32_t)s->count > room)
            s->count = room;
        room -= s->count;
        total += s->count;
        s->flags |= pinflags;
        if (p == np - 1 || room == 0)
            s->flags |= SEG_FINAL;
        push(a, s);
    }
    if (total)
        a->flags &= ~SEG_FINAL;
    else
        a->flags |= SEG_FINAL;
    board_irq_restore(st);
    c->stopping = 1;
    c->planned = p1 + (neg ? -(int32_t)total : (int32_t)total);
}

void stepper_decelerate(void)
{
    for (uint8_t k = 0; k < NAXES; k++)
        decelerate_axis(k);
}

void stepper_halt(void)
{
    for (uint8_t k = 0; k < NAXES; k++) {
        struct axis_rt *a = &stepper_rt[k];
        irqstate_t st = board_irq_save();
        a->qhead = a->qtail;
        uint8_t pending = board_step_cancel(k);
        uint8_t neg = a->flags & SEG_NEG;
        board_irq_restore(st);
        axis_cfg[k].armed = 0;
        axis_cfg[k].planned = stepper_position(k) + (pending ? (neg ? -1 : 1) : 0);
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
        struct axis_rt *a = &stepper_rt[k];
        irqstate_t st = board_irq_save();
        uint8_t ev = a->event;
        a->event = 0;
        uint32_t last = a->next;
        board_irq_restore(st);
        if (ev & EV_IDLE) {
            axis_cfg[k].armed = 0;
            axis_cfg[k].stopping = 0;
        }
        if (ev & EV_UNDERRUN) {
            axis_cfg[k].planned = stepper_position(k);
            fault_raise(FAULT_UNDERRUN, k, last);
        }
    }
}
