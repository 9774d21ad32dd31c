/* Sequence handling as hardware/PROTOCOL.md §3 (and the Python emulator):
 * in order -> execute (then any held frames that now follow); up to
 * WINDOW-1 ahead -> hold and NAK the gap; behind -> resend the cached reply.
 * identify restarts the numbering at its SEQ. */
#include <string.h>
#include "board.h"
#include "config.h"
#include "dispatch.h"
#include "fault.h"
#include "frame.h"
#include "msgtable.h"
#include "session.h"
#include "stepper.h"

struct held {
    uint8_t valid, seq, type, len;
    uint8_t p[MAX_PAYLOAD];
};

struct cached {
    uint8_t valid, seq, len;
    uint8_t b[REPLY_MAX + 6];
};

static uint8_t expected;
static struct held held[WINDOW - 1];
static struct cached cache[REPLY_CACHE];
static uint32_t duplicates, resent;

uint32_t session_duplicates(void) { return duplicates; }
uint32_t session_resent(void) { return resent; }

static void send(const uint8_t *b, uint8_t n)
{
    while (n--) {
        while (!board_uart_try_put(*b)) {
            board_idle();
        }
        b++;
    }
}

/* encode a frame into out (>= len + 6 bytes); returns its length */
static uint8_t frame_encode(uint8_t *out, uint8_t seq, const struct reply *r)
{
    out[0] = FRAME_SYNC;
    out[1] = r->len + 2;
    out[2] = seq;
    out[3] = r->type;
    memcpy(out + 4, r->p, r->len);
    uint16_t c = crc16(out + 1, r->len + 3, 0xFFFF);
    out[4 + r->len] = c >> 8;
    out[5 + r->len] = c & 0xFF;
    return r->len + 6;
}

static struct held *held_find(uint8_t seq)
{
    for (uint8_t i = 0; i < WINDOW - 1; i++)
        if (held[i].valid && held[i].seq == seq)
            return &held[i];
    return 0;
}

static void execute(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t len)
{
    static struct reply r;
    dispatch(seq, type, p, len, &r);
    struct cached *c = &cache[seq % REPLY_CACHE];
    c->valid = 1;
    c->seq = seq;
    c->len = frame_encode(c->b, seq, &r);
    expected = seq + 1;
    send(c->b, c->len);
}

void session_frame(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t len)
{
    fault_feed(board_clock());
    if (type == MSG_IDENTIFY) {
        memset(cache, 0, sizeof cache);
        for (uint8_t i = 0; i < WINDOW - 1; i++)
            held[i].valid = 0;
        expected = seq;
    }
    uint8_t diff = seq - expected;
    if (diff == 0) {
        execute(seq, type, p, len);
        struct held *h;
        while ((h = held_find(expected)) != 0) {
            h->valid = 0;       /* the slot stays intact until reused */
            execute(h->seq, h->type, h->p, h->len);
        }
    } else if (diff < 128) {    /* a frame is missing before this one */
        if (held_find(seq)) {
            duplicates++;
        } else if (diff < WINDOW) {
            for (uint8_t i = 0; i < WINDOW - 1; i++)
                if (!held[i].valid) {
                    held[i].valid = 1;
                    held[i].seq = seq;
                    held[i].type = type;
                    held[i].len = len;
                    memcpy(held[i].p, p, len);
                    break;
                }
        }
        struct reply r;
        dispatch_nak(expected, &r);
        uint8_t out[16];
        send(out, frame_encode(out, seq, &r));
    } else {                    /* a retransmission of a frame already executed */
        duplicates++;
        struct cached *c = &cache[seq % REPLY_CACHE];
        if (c->valid && c->seq == seq) {
            resent++;
            send(c->b, c->len);
        }
    }
}
