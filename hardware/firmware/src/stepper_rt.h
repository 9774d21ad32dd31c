/* The segment ring of one axis, shared by the main loop (stepper.c, the
 * producer) and the board's step interrupt (the consumer).
 *
 * The interrupt computes every step itself from the segment it runs (as
 * Klipper's stepper does): at each rising edge it adds the interval to the
 * step time and the add to the interval, and at the end of a segment it takes
 * the next one from the ring.  The main loop only queues segments; nothing it
 * does (frame decoding, replies, stop ramps) can starve the steps.
 *
 * Time arithmetic is Q16 (16 fraction bits, of which the protocol's Q12 uses
 * the top 12: the Q16 sums are the Q12 sums exactly).  A "fast" segment has
 * every interval below FAST_MAX ticks, so the step after each rising edge is
 * less than FAR ticks ahead and a 16-bit output compare reaches it exactly
 * once: the interrupt then needs only 32-bit sums of the time's low 32 bits
 * (16-bit tick, 16-bit fraction).  Other ("slow") segments run in 48 bits
 * and reach steps more than FAR ticks away through intermediate compares
 * (WAIT) that do not touch the pin.
 */
#ifndef STEPPER_RT_H
#define STEPPER_RT_H
#include <stdint.h>
#include "config.h"

#define SLOTS (QUEUE_CAPACITY + 4)   /* queued + running + executed, not yet folded */
#define FAR 0x8000u
#define WAIT_STEP 0x4000u
#define FAST_MAX 0x7F00u             /* ticks: intervals of a fast segment stay below */

#define SEG_NEG 1
#define SEG_FINAL 2
#define SEG_DIRPIN 4                 /* DIR pin level of the segment */
#define SEG_SLOW 8
#define SEG_RAMP 16                  /* a stop ramp (or a segment cut by a stop): not counted in done */
#define SEG_CONST 32                 /* add = 0: a constant rate (the fast path skips iv += add) */

enum { RT_IDLE = 0, RT_STEP = 1, RT_WAIT = 2 };
#define EV_EMPTY 1                   /* the axis stopped: no segment after the last step */

struct seg {
    uint32_t iv;                     /* first interval, Q16, low 32 bits */
    int32_t add;                     /* interval change per step, Q16, low 32 bits */
    uint16_t ivh;                    /* interval bits 32..47 (slow segments) */
    int8_t addh;                     /* add bits 32..39, sign-extended (slow segments) */
    uint8_t flags;
    uint16_t count;
    uint32_t start;                  /* index of its first step in the axis's step stream */
};

/* One running state of an axis's fast steps: the Q16 interval to the step
 * after the programmed one, its change per step, and the steps left after
 * it.  Each axis has two: one runs the current segment, the other is staged
 * with the next segment beforehand (the board's interrupt, at a time it has
 * to spare), so that a segment change is a switch of block, not a load. */
struct blk {
    uint32_t iv;
    int32_t add;
    uint16_t left;
    uint8_t dir;                     /* staged: SEG_DIRPIN or 0, the DIR level of its segment */
};

/* The interrupt's state of one axis.  In RT_STEP the compare unit holds the
 * rising edge at tick (t >> 16); after it come `left` more steps (of the
 * running block, b[cur]) of the current segment (the one in the slot before
 * `next`).  `next` is the ring slot the interrupt takes next, `head` the
 * slot the main loop fills next: next == head is an empty queue.  A staged
 * block holds q[next] and does not advance `next` until it runs.  The steps
 * executed need no counter in the interrupt: they are that segment's
 * start + count - left, less one while the programmed edge has not risen
 * (stepper.c exec_now). */
struct axis_rt {
    uint32_t t;                      /* Q16 time of the programmed rising edge (low 32 bits) */
    struct blk b[2];
    volatile uint8_t cur;            /* the running block */
    volatile uint16_t late;          /* rising edges that could not be placed on their tick */
    volatile uint8_t mode;           /* compare unit: idle / next compare is a step / is a wait */
    volatile uint8_t event;
    volatile uint8_t next;
    volatile uint8_t head;
    uint8_t slow;                    /* the current segment is slow */
    uint8_t halt;                    /* cancelled after the edge rose: stop after this pulse */
    uint8_t dirpin;                  /* DIR level set last as SEG_DIRPIN or 0 (0xFF: unknown) */
    struct seg *qp;                  /* &q[next] (the interrupt's fast path) */
    uint16_t th;                     /* slow: tick bits 16..31 of t */
    uint16_t ivh;                    /* slow: interval bits 32..47 */
    int8_t addh;
    uint32_t wtarget, wcp;           /* WAIT: tick of the rising edge to come, of the programmed compare */
    struct seg q[SLOTS];
};

extern struct axis_rt stepper_rt[3];

/* the running block (interrupts disabled, or in the interrupt) */
static inline struct blk *rt_run(struct axis_rt *a) { return &a->b[a->cur]; }

static inline uint8_t slot_next(uint8_t i) { return (uint8_t)(i + 1) == SLOTS ? 0 : i + 1; }

/* the slot the interrupt takes next (interrupts disabled) */
static inline void rt_set_next(struct axis_rt *a, uint8_t i)
{
    a->next = i;
    a->qp = &a->q[i];
}

#endif
