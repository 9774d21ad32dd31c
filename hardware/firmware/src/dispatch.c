/* Decoding by the message table generated from hardware/protocol.py, and the
 * handlers of the host's commands (the behaviour of BoardCore in
 * hardware/emulator.py; range rules of hardware/PROTOCOL.md). */
#include <string.h>
#define MSGTABLE_DEFINE
#include "msgtable.h"
#include "board.h"
#include "config.h"
#include "dispatch.h"
#include "fault.h"
#include "frame.h"
#include "session.h"
#include "stepper.h"

enum { E_BAD_ARGUMENT = 1, E_FAULT_LATCHED, E_NOT_CONFIGURED, E_NOT_ENABLED, E_BUSY,
       E_POSITION_NOT_READ, E_QUEUE_FULL, E_NOT_ARMED, E_UNKNOWN_MESSAGE };
enum { FL_MOVING = 1, FL_ARMED = 2, FL_STOPPING = 4, FL_POSITION_READ = 8, FL_CONFIGURED = 16,
       FL_ESTOP_INPUT = 32 };

#define INT32_LO (-2147483647LL)
#define INT32_HI 2147483647LL

static const struct msgdef *lookup(uint8_t id)
{
    for (uint8_t i = 0; i < MSG_COUNT; i++)
        if (MSGTABLE[i].id == id)
            return &MSGTABLE[i];
    return 0;
}

/* ------------------------------------------------------------ decoding */

/* strict UTF-8 (as Python's decoder: no overlongs, surrogates or > U+10FFFF) */
static uint8_t utf8_ok(const uint8_t *s, uint8_t n)
{
    uint8_t i = 0;
    while (i < n) {
        uint8_t c = s[i++], k;
        uint32_t cp;
        if (c < 0x80)
            continue;
        if (c >= 0xC2 && c <= 0xDF) { k = 1; cp = c & 0x1F; }
        else if (c >= 0xE0 && c <= 0xEF) { k = 2; cp = c & 0x0F; }
        else if (c >= 0xF0 && c <= 0xF4) { k = 3; cp = c & 0x07; }
        else return 0;
        if (i + k > n)
            return 0;
        for (uint8_t j = 0; j < k; j++) {
            uint8_t d = s[i++];
            if ((d & 0xC0) != 0x80)
                return 0;
            cp = (cp << 6) | (d & 0x3F);
        }
        if ((k == 2 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF))) || (k == 3 && (cp < 0x10000 || cp > 0x10FFFF)))
            return 0;
    }
    return 1;
}

/* decode fields kinds[0..nk) at *pos into v (signed fields as int64 bits) */
static int8_t get_fields(const char *kinds, uint8_t nk, const uint8_t *p, uint8_t len,
                         uint8_t *pos, uint64_t *v)
{
    for (uint8_t i = 0; i < nk; i++) {
        uint64_t x;
        if (vlq_get(p, len, pos, &x))
            return -1;
        if (kinds[i] == 'i') {
            x = (uint64_t)vlq_unzigzag(x);
        } else if (kinds[i] == 's') {
            if (x > (uint64_t)(len - *pos) || !utf8_ok(p + *pos, (uint8_t)x))
                return -1;
            *pos += (uint8_t)x;
        }
        if (v)
            v[i] = x;
    }
    return 0;
}

/* the whole payload is well formed (fields, repeated group, no trailing bytes) */
static int8_t check_payload(const struct msgdef *d, const uint8_t *p, uint8_t len, uint64_t *v)
{
    uint8_t nk = strlen(d->kinds), pos = 0;
    uint8_t nfix = d->group < 0 ? nk : (uint8_t)d->group;
    if (get_fields(d->kinds, nfix, p, len, &pos, v))
        return -1;
    if (d->group >= 0)
        while (pos < len) {
            if (get_fields(d->kinds + nfix, nk - nfix, p, len, &pos, 0))
                return -1;
        }
    return pos == len ? 0 : -1;
}

/* ------------------------------------------------------------ encoding */

static void encode(struct reply *r, uint8_t id, const int32_t *v, const char *str)
{
    const struct msgdef *d = lookup(id);
    r->type = id;
    r->len = 0;
    for (uint8_t i = 0; d->kinds[i]; i++) {
        uint8_t *o = r->p + r->len;
        if (d->kinds[i] == 'u') {
            r->len += vlq_put_u(o, (uint32_t)v[i]);
        } else if (d->kinds[i] == 'i') {
            r->len += vlq_put_i(o, v[i]);
        } else {
            uint8_t n = strlen(str);
            o[0] = n;           /* n < 128: one VLQ byte */
            memcpy(o + 1, str, n);
            r->len += n + 1;
        }
    }
}

static uint8_t error(struct reply *r, uint8_t code, int32_t axis, int32_t detail)
{
    int32_t v[MSG_ERROR_NFIELDS];
    v[F_ERROR_CODE] = code;
    v[F_ERROR_AXIS] = axis;
    v[F_ERROR_DETAIL] = detail;
    encode(r, MSG_ERROR, v, 0);
    return 1;
}

static uint8_t flags(void)
{
    uint8_t f = 0;
    if (stepper_moving())
        f |= FL_MOVING;
    if (axis_cfg[0].armed || axis_cfg[1].armed || axis_cfg[2].armed)
        f |= FL_ARMED;
    if (stepper_stopping_active())
        f |= FL_STOPPING;
    if (fault.position_read)
        f |= FL_POSITION_READ;
    if (axis_cfg[0].configured && axis_cfg[1].configured && axis_cfg[2].configured)
        f |= FL_CONFIGURED;
    if (board_estop_input())
        f |= FL_ESTOP_INPUT;
    return f;
}

static void ack(struct reply *r, uint8_t seq, uint32_t now)
{
    int32_t v[MSG_ACK_NFIELDS];
    v[F_ACK_NEXT] = (uint8_t)(seq + 1);
    v[F_ACK_CLOCK] = now;
    v[F_ACK_FAULT] = fault.code;
    v[F_ACK_FLAGS] = flags();
    v[F_ACK_DONE1] = stepper_done(0);
    v[F_ACK_DONE2] = stepper_done(1);
    v[F_ACK_DONE3] = stepper_done(2);
    encode(r, MSG_ACK, v, 0);
}

void dispatch_nak(uint8_t expected, struct reply *r)
{
    int32_t v[MSG_NAK_NFIELDS];
    v[F_NAK_EXPECTED] = expected;
    encode(r, MSG_NAK, v, 0);
}

/* ------------------------------------------------------------ commands */

static void identity(struct reply *r)
{
    int32_t v[MSG_IDENTITY_NFIELDS];
    v[F_IDENTITY_VERSION] = PROTOCOL_VERSION;
    v[F_IDENTITY_AXES] = NAXES;
    v[F_IDENTITY_CAPABILITIES] = 0;
    v[F_IDENTITY_CLOCK_HZ] = BOARD_CLOCK_HZ;
    v[F_IDENTITY_QUEUE_CAPACITY] = QUEUE_CAPACITY;
    v[F_IDENTITY_FRAC_BITS] = FRAC_BITS;
#ifdef F_IDENTITY_MAX_RATE_AXIS
    v[F_IDENTITY_MAX_RATE_AXIS] = MAX_RATE_AXIS;
    v[F_IDENTITY_MAX_RATE_TOTAL] = MAX_RATE_TOTAL;
#endif
#ifdef F_IDENTITY_WINDOW
    v[F_IDENTITY_WINDOW] = WINDOW;
#endif
    encode(r, MSG_IDENTITY, v, FIRMWARE_NAME);
}

static void status(struct reply *r, uint32_t now)
{
    int32_t v[MSG_STATUS_NFIELDS];
    if (!stepper_moving())
        fault.position_read = 1;
    v[F_STATUS_CLOCK] = now;
    v[F_STATUS_FLAGS] = flags();
    v[F_STATUS_FAULT] = fault.code;
    v[F_STATUS_FAULT_AXIS] = fault.axis;
    v[F_STATUS_ENABLED] = (axis_cfg[0].enabled ? 1 : 0) | (axis_cfg[1].enabled ? 2 : 0) | (axis_cfg[2].enabled ? 4 : 0);
    v[F_STATUS_POS1] = stepper_position(0);
    v[F_STATUS_POS2] = stepper_position(1);
    v[F_STATUS_POS3] = stepper_position(2);
    v[F_STATUS_DEPTH1] = stepper_depth(0);
    v[F_STATUS_DEPTH2] = stepper_depth(1);
    v[F_STATUS_DEPTH3] = stepper_depth(2);
    v[F_STATUS_EXEC1] = stepper_executed(0);
    v[F_STATUS_EXEC2] = stepper_executed(1);
    v[F_STATUS_EXEC3] = stepper_executed(2);
    v[F_STATUS_DONE1] = stepper_done(0);
    v[F_STATUS_DONE2] = stepper_done(1);
    v[F_STATUS_DONE3] = stepper_done(2);
    v[F_STATUS_RX_REJECTED] = frame_rejected() + board_uart_overruns();
    v[F_STATUS_RX_DUPLICATES] = session_duplicates();
    v[F_STATUS_TX_RESENT] = session_resent();
    v[F_STATUS_WATCHDOG_MS] = fault.watchdog_ticks / (BOARD_CLOCK_HZ / 1000);
    encode(r, MSG_STATUS, v, 0);
}

/* configure_axis range rules (PROTOCOL.md 5a): 0 = fine, else 1 + index of
 * the first bad field, in order */
static uint8_t axis_args_bad(const uint64_t *v)
{
    int64_t dir = (int64_t)v[F_CONFIGURE_AXIS_DIR];
    int64_t lo = (int64_t)v[F_CONFIGURE_AXIS_MIN_STEPS], hi = (int64_t)v[F_CONFIGURE_AXIS_MAX_STEPS];
    uint64_t rate = v[F_CONFIGURE_AXIS_MAX_RATE_HZ], acc = v[F_CONFIGURE_AXIS_MAX_ACCEL];
    if (v[F_CONFIGURE_AXIS_KIND] > 1)
        return 1 + F_CONFIGURE_AXIS_KIND;
    if (v[F_CONFIGURE_AXIS_STEPS_PER_REV] < 1 || v[F_CONFIGURE_AXIS_STEPS_PER_REV] > (1UL << 24))
        return 1 + F_CONFIGURE_AXIS_STEPS_PER_REV;
    if (v[F_CONFIGURE_AXIS_TRANSMISSION_MICRO] < 1 || v[F_CONFIGURE_AXIS_TRANSMISSION_MICRO] > 0xFFFFFFFFULL)
        return 1 + F_CONFIGURE_AXIS_TRANSMISSION_MICRO;
    if (dir != 1 && dir != -1)
        return 1 + F_CONFIGURE_AXIS_DIR;
    if (lo < INT32_LO || lo > INT32_HI)
        return 1 + F_CONFIGURE_AXIS_MIN_STEPS;
    if (hi < INT32_LO || hi > INT32_HI || hi <= lo)
        return 1 + F_CONFIGURE_AXIS_MAX_STEPS;
    if (rate < 1 || rate > MAX_RATE_AXIS)
        return 1 + F_CONFIGURE_AXIS_MAX_RATE_HZ;
    if (acc < 1 || acc > 0xFFFFFFFFULL || rate > 2 * acc)
        return 1 + F_CONFIGURE_AXIS_MAX_ACCEL;
    return 0;
}

static uint8_t cmd_configure_axis(struct reply *r, const uint64_t *v)
{
    uint64_t k = v[F_CONFIGURE_AXIS_AXIS];
    if (k >= NAXES)
        return error(r, E_BAD_ARGUMENT, -1, F_CONFIGURE_AXIS_AXIS);
    uint8_t bad = axis_args_bad(v);
    if (bad)
        return error(r, E_BAD_ARGUMENT, k, bad - 1);
    if (stepper_moving())
        return error(r, E_BUSY, k, 0);
    struct axis_cfg *c = &axis_cfg[k];
    c->kind = v[F_CONFIGURE_AXIS_KIND];
    c->steps_per_rev = v[F_CONFIGURE_AXIS_STEPS_PER_REV];
    c->transmission_micro = v[F_CONFIGURE_AXIS_TRANSMISSION_MICRO];
    c->dir_sign = (int64_t)v[F_CONFIGURE_AXIS_DIR] < 0 ? -1 : 1;
    c->min_steps = (int32_t)v[F_CONFIGURE_AXIS_MIN_STEPS];
    c->max_steps = (int32_t)v[F_CONFIGURE_AXIS_MAX_STEPS];
    c->max_rate_hz = v[F_CONFIGURE_AXIS_MAX_RATE_HZ];
    c->max_accel = v[F_CONFIGURE_AXIS_MAX_ACCEL];
    uint32_t sp = BOARD_CLOCK_HZ / c->max_rate_hz;    /* floor(clock_hz / max_rate_hz) - 1, >= 1 */
    c->min_spacing = sp > 2 ? sp - 1 : 1;
    c->configured = 1;
    return 0;
}

static uint8_t cmd_enable(struct reply *r, uint64_t mask, uint8_t on)
{
    if (mask >> NAXES)
        return error(r, E_BAD_ARGUMENT, -1, 0);
    if (!on && stepper_moving())
        return error(r, E_BUSY, -1, 0);
    for (uint8_t k = 0; k < NAXES; k++)
        if (on && (mask >> k & 1) && !axis_cfg[k].configured)
            return error(r, E_NOT_CONFIGURED, k, 0);
    for (uint8_t k = 0; k < NAXES; k++)
        if (mask >> k & 1) {
            axis_cfg[k].enabled = on;
            board_enable(k, on);
        }
    return 0;
}

static uint8_t cmd_move_start(struct reply *r, uint64_t clock)
{
    if (clock > 0xFFFFFFFFULL)
        return error(r, E_BAD_ARGUMENT, -1, 0);
    if (fault.code)
        return error(r, E_FAULT_LATCHED, fault.axis, fault.code);
    if (stepper_moving())
        return error(r, E_BUSY, -1, 0);
    for (uint8_t k = 0; k < NAXES; k++) {
        if (!axis_cfg[k].configured)
            return error(r, E_NOT_CONFIGURED, k, 0);
        if (!axis_cfg[k].enabled)
            return error(r, E_NOT_ENABLED, k, 0);
    }
    stepper_arm((uint32_t)clock);
    fault.position_read = 0;
    return 0;
}

static uint8_t cmd_queue_steps(struct reply *r, const uint8_t *p, uint8_t len, uint32_t now)
{
    if (fault.code)
        return error(r, E_FAULT_LATCHED, fault.axis, fault.code);
    const char *kinds = lookup(MSG_QUEUE_STEPS)->kinds;
    uint8_t per_axis[NAXES] = {0, 0, 0}, pos = 0, item = 0;
    uint64_t v[MSG_QUEUE_STEPS_NFIELDS];
    while (pos < len) {
        get_fields(kinds, MSG_QUEUE_STEPS_NFIELDS, p, len, &pos, v);
        uint64_t h = v[F_QUEUE_STEPS_HEAD];
        if ((h & 3) >= NAXES || (h >> 4))
            return error(r, E_BAD_ARGUMENT, -1, item);
        per_axis[h & 3]++;
        item++;
    }
    for (uint8_t k = 0; k < NAXES; k++) {
        if (!per_axis[k])
            continue;
        if (!axis_cfg[k].enabled)
            return error(r, E_NOT_ENABLED, k, 0);
        if (!axis_cfg[k].armed)
            return error(r, E_NOT_ARMED, k, 0);
        uint16_t q = stepper_queued(k);
        if (q + per_axis[k] > QUEUE_CAPACITY)
            return error(r, E_QUEUE_FULL, k, q);
    }
    pos = 0;
    while (pos < len) {
        get_fields(kinds, MSG_QUEUE_STEPS_NFIELDS, p, len, &pos, v);
        uint8_t h = v[F_QUEUE_STEPS_HEAD], k = h & 3;
        if (!axis_cfg[k].armed)     /* a final segment came earlier in this frame */
            return error(r, E_NOT_ARMED, k, 0);
        uint64_t count = v[F_QUEUE_STEPS_COUNT];
        uint8_t f = stepper_segment_valid(count, v[F_QUEUE_STEPS_INTERVAL], (int64_t)v[F_QUEUE_STEPS_ADD])
            ? stepper_segment(k, h & 4, h & 8, (uint16_t)count, v[F_QUEUE_STEPS_INTERVAL],
                              (int64_t)v[F_QUEUE_STEPS_ADD], now)
            : FAULT_BAD_SEGMENT;
        if (f) {
            fault_raise(f, f == FAULT_ESTOP ? -1 : (int8_t)k, now);
            return 0;
        }
    }
    return 0;
}

static uint8_t cmd_clear_fault(struct reply *r)
{
    if (stepper_moving())
        return error(r, E_BUSY, -1, 0);
    if (board_estop_input())    /* the pin still asserted: the stop cannot be cleared */
        return error(r, E_FAULT_LATCHED, -1, FAULT_ESTOP);
    if (fault.code && !fault.position_read)
        return error(r, E_POSITION_NOT_READ, fault.axis, fault.code);
    fault.code = FAULT_NONE;
    fault.axis = -1;
    return 0;
}

/* run one command; 1 when it wrote its own reply (identity, status, error) */
static uint8_t run(uint8_t type, const uint64_t *v, const uint8_t *p, uint8_t len, struct reply *r, uint32_t now)
{
    switch (type) {
    case MSG_IDENTIFY:
        identity(r);
        return 1;
    case MSG_HEARTBEAT:
        return 0;
    case MSG_CONFIGURE_AXIS:
        return cmd_configure_axis(r, v);
    case MSG_CONFIGURE_BOARD: {
        uint64_t ms = v[F_CONFIGURE_BOARD_WATCHDOG_MS];
        if (ms < 10 || ms > 10000)
            return error(r, E_BAD_ARGUMENT, -1, 0);
        fault.watchdog_ticks = (uint32_t)ms * (BOARD_CLOCK_HZ / 1000);
        return 0;
    }
    case MSG_ENABLE:
        return cmd_enable(r, v[F_ENABLE_AXES], 1);
    case MSG_DISABLE:
        return cmd_enable(r, v[F_DISABLE_AXES], 0);
    case MSG_SET_POSITION: {
        uint64_t k = v[F_SET_POSITION_AXIS];
        int64_t pos = (int64_t)v[F_SET_POSITION_POSITION];
        if (k >= NAXES)
            return error(r, E_BAD_ARGUMENT, -1, 0);
        if (pos < INT32_LO || pos > INT32_HI ||
            (axis_cfg[k].configured && (pos < axis_cfg[k].min_steps || pos > axis_cfg[k].max_steps)))
            return error(r, E_BAD_ARGUMENT, k, F_SET_POSITION_POSITION);
        if (stepper_moving())
            return error(r, E_BUSY, k, 0);
        stepper_set_position(k, (int32_t)pos);
        return 0;
    }
    case MSG_MOVE_START:
        return cmd_move_start(r, v[F_MOVE_START_CLOCK]);
    case MSG_QUEUE_STEPS:
        return cmd_queue_steps(r, p, len, now);
    case MSG_GET_STATUS:
        status(r, now);
        return 1;
    case MSG_STOP:
        stepper_decelerate();
        fault.position_read = 0;
        return 0;
    case MSG_ESTOP:
        fault_raise(FAULT_ESTOP, -1, now);
        return 0;
    case MSG_CLEAR_FAULT:
        return cmd_clear_fault(r);
    default:                    /* a board -> host message sent to the board */
        return error(r, E_UNKNOWN_MESSAGE, -1, 0);
    }
}

void dispatch(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t len, struct reply *r)
{
    uint32_t now = board_clock();
    const struct msgdef *d = lookup(type);
    uint64_t v[MSG_MAX_FIELDS];
    if (!d) {
        error(r, E_UNKNOWN_MESSAGE, -1, type);
        return;
    }
    if (check_payload(d, p, len, v)) {
        error(r, E_BAD_ARGUMENT, -1, type);
        return;
    }
    if (!run(type, v, p, len, r, now))
        ack(r, seq, board_clock());
}
