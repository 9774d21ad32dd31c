/* Segment queues and step timing, main-loop side: range/rate/limit checks,
 * queueing segments into the rings (stepper_rt.h) whose steps the board's
 * interrupts compute and time, position/done accounting, arming and stopping. */
#ifndef STEPPER_H
#define STEPPER_H
#include <stdint.h>

#define NAXES 3

struct axis_cfg {
    uint8_t configured, kind, enabled, armed, stopping;
    int8_t dir_sign;
    uint32_t steps_per_rev, transmission_micro;
    int32_t min_steps, max_steps;
    uint32_t max_rate_hz, max_accel;
    uint32_t min_spacing;       /* ticks, the pulse-spacing rule */
    int32_t planned;            /* position after everything queued */
    uint32_t tail_tick;         /* tick of the last queued step (or the anchor) */
    uint8_t tail_is_step;
};

extern struct axis_cfg axis_cfg[NAXES];

void stepper_init(void);
uint8_t stepper_active(uint8_t k);      /* a segment runs or is queued */
uint8_t stepper_moving(void);
int32_t stepper_position(uint8_t k);
uint32_t stepper_executed(uint8_t k);
uint32_t stepper_done(uint8_t k);
uint16_t stepper_depth(uint8_t k);      /* queued + running */
uint16_t stepper_queued(uint8_t k);     /* queued, not running */
void stepper_set_position(uint8_t k, int32_t p);

uint8_t stepper_segment_valid(uint64_t count, uint64_t interval, int64_t add);
/* one segment of queue_steps: 0 when queued, else the Fault code */
uint8_t stepper_segment(uint8_t k, uint8_t neg, uint8_t final, uint16_t count,
                        uint64_t interval, int64_t add, uint32_t now);

void stepper_arm(uint32_t clock);       /* move_start */
void stepper_decelerate(void);          /* stop, and every fault but ESTOP */
void stepper_halt(void);                /* ESTOP: pulses stop at once */
void stepper_poll(void);                /* accounting, events -> faults */
uint8_t stepper_any_stopping(void);
uint8_t stepper_stopping_active(void);
uint32_t stepper_late(void);            /* edges not placed on their tick (diagnostic) */

#endif
