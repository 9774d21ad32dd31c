/* Board file: Arduino Mega 2560 (ATmega2560 @ 16 MHz).
 *
 * Pins (docs/firmware.md has the table):
 *   STEP1 OC1A PB5 D11   STEP2 OC3A PE3 D5   STEP3 OC4A PH3 D6
 *   DIR1..3    PA0..PA2  D22, D23, D24
 *   ENABLE1..3 PC0..PC2  D37, D36, D35
 *   ESTOP      PE4 (INT4) D2, active low, internal pull-up
 *   FAULT LED  PB7 D13 (the on-board LED "L"; its OC0A/OC1C functions are unused)
 *   UART0      PE0/PE1 (the USB-serial bridge), 115200 8N1
 *
 * Timers 1, 3, 4 and 5 run in normal mode at 16 MHz / 8 = 2 MHz, started
 * together (GTCCR TSM/PSRSYNC), so TCNT1 = TCNT3 = TCNT4 = TCNT5 is the low
 * half of the board clock.  Each STEP pin is
 * driven by its timer's output-compare unit in toggle mode: the rising edge
 * is made by the hardware on the tick the segment names (OCRnA = tick - 1
 * matches one timer clock before, the pin toggles as TCNT reaches the tick);
 * the interrupt then programs the falling edge STEP_PULSE_TICKS later, waits
 * for it and programs the next rising edge.  Timer5 (same clock) gives the
 * millisecond tick and, with it, the high part of the 32-bit board clock.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include "board.h"
#include "config.h"
#include "stepper_rt.h"

/* the chip and clock for simavr (libsimavr-dev); a build without it runs the same */
#if defined(__has_include)
#if __has_include("avr_mcu_section.h")
#include "avr_mcu_section.h"
AVR_MCU(16000000, "atmega2560");
#endif
#endif

#define BAUD_UBRR 16            /* U2X: 16 MHz / (8 * (16 + 1)) = 117 647 baud (-2.1 %: the Arduino setting) */
#define MS_TICKS 2000

static volatile uint32_t tick_base;     /* board tick of the last millisecond compare */
static volatile uint32_t millis;
static volatile uint8_t rx_buf[256], tx_buf[256];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint32_t rx_overruns;
static volatile uint8_t estop_edge;
static volatile uint8_t wake;

/* ------------------------------------------------------------ clock */

/* the 32-bit clock: the last millisecond tick plus the 16-bit counter since
 * (less than 65536 ticks as long as the millisecond interrupt runs) */
uint32_t board_clock(void)
{
    uint8_t s = SREG;
    cli();
    uint16_t lo = TCNT5;
    uint32_t base = tick_base;
    SREG = s;
    return base + (uint16_t)(lo - (uint16_t)base);
}

uint32_t board_millis(void)
{
    uint8_t s = SREG;
    cli();
    uint32_t m = millis;
    SREG = s;
    return m;
}

irqstate_t board_irq_save(void)
{
    uint8_t s = SREG;
    cli();
    return s;
}

void board_irq_restore(irqstate_t s) { SREG = s; }

/* Timer5 has the millisecond tick to itself: simavr re-arms all compares of
 * a timer on every OCR write, and a write that coincides with another
 * compare of the same timer can lose it; the step timers have one compare each. */
ISR(TIMER5_COMPA_vect)
{
    OCR5A += MS_TICKS;
    tick_base += MS_TICKS;
    millis++;
}

/* ------------------------------------------------------------ UART */

ISR(USART0_RX_vect)
{
    uint8_t st = UCSR0A;
    uint8_t b = UDR0;
    uint8_t h = rx_head + 1;
    if (st & _BV(DOR0))
        rx_overruns++;
    if (h == rx_tail) {
        rx_overruns++;
        return;
    }
    rx_buf[rx_head] = b;
    rx_head = h;
}

ISR(USART0_UDRE_vect)
{
    uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSR0B &= ~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[t];
    tx_tail = t + 1;
}

int16_t board_uart_get(void)
{
    uint8_t t = rx_tail;
    if (t == rx_head)
        return -1;
    uint8_t b = rx_buf[t];
    rx_tail = t + 1;
    return b;
}

uint8_t board_uart_try_put(uint8_t b)
{
    uint8_t h = tx_head;
    if ((uint8_t)(h + 1) == tx_tail)
        return 0;
    tx_buf[h] = b;
    tx_head = h + 1;
    UCSR0B |= _BV(UDRIE0);
    return 1;
}

uint32_t board_uart_overruns(void)
{
    uint8_t s = SREG;
    cli();
    uint32_t n = rx_overruns;
    SREG = s;
    return n;
}

/* ------------------------------------------------------------ GPIO */

void board_enable(uint8_t axis, uint8_t on)
{
    uint8_t level = ENABLE_ACTIVE_HIGH ? on : !on;
    uint8_t s = SREG;
    cli();
    if (level)
        PORTC |= _BV(axis);
    else
        PORTC &= ~_BV(axis);
    SREG = s;
}

void board_dir(uint8_t axis, uint8_t level)
{
    uint8_t s = SREG;
    cli();
    if (level)
        PORTA |= _BV(axis);
    else
        PORTA &= ~_BV(axis);
    SREG = s;
}

void board_fault_led(uint8_t on)
{
    if (on)
        PORTB |= _BV(PB7);
    else
        PORTB &= ~_BV(PB7);
}

uint8_t board_estop_input(void) { return !(PINE & _BV(PE4)); }

uint8_t board_estop_take(void)
{
    uint8_t s = SREG;
    cli();
    uint8_t e = estop_edge;
    estop_edge = 0;
    SREG = s;
    return e;
}

ISR(INT4_vect)
{
    /* stop pulsing at once; the main loop latches the fault */
    estop_edge = 1;
    wake = 1;
    for (uint8_t k = 0; k < 3; k++)
        board_step_cancel(k);
}

/* ------------------------------------------------------------ steps */

#define COM_TOGGLE(N) _BV(COM##N##A0)
#define RMASK (RING - 1)
#define LOW_WATER (RING / 2 - 16)   /* below the refill threshold of stepper_poll */

/* The step interrupt of axis K on timer N.  In RT_STEP mode it runs right
 * after the rising edge the compare unit made on the tick in OCRnA + 1: it
 * programs the falling edge (at least STEP_PULSE_TICKS after the rise), pops
 * the next entry, waits for the falling edge and programs the next compare.
 * An entry that is already too close is moved later and counted as late
 * (never lost: a missed 16-bit compare would cost a whole timer period). */
/* program compare tick `tk` (the edge at TCNT = tk + 1) at least `lead`
 * ticks ahead (the write follows the read within a few cycles) */
#define PROGRAM_FAST(N, tk, lead)                                               \
    do {                                                                        \
        uint16_t now_ = TCNT##N;                                                \
        if ((int16_t)((tk) - now_) < (int16_t)(lead))                           \
            (tk) = now_ + (lead);                                               \
        OCR##N##A = (tk);                                                       \
    } while (0)

/* the same for a rising edge, with a check that the write did not miss it */
#define PROGRAM(N, tk, lead, on_late)                                           \
    do {                                                                        \
        uint16_t now_ = TCNT##N;                                                \
        if ((int16_t)((tk) - now_) < (int16_t)(lead)) {                         \
            (tk) = now_ + (lead);                                               \
            on_late;                                                            \
        }                                                                       \
        OCR##N##A = (tk);                                                       \
        now_ = TCNT##N;                                                         \
        if ((int16_t)(now_ - (tk)) > 0 && !(TIFR##N & _BV(OCF##N##A))) {        \
            (tk) = now_ + 3;            /* passed during the write */           \
            OCR##N##A = (tk);                                                   \
            on_late;                                                            \
        }                                                                       \
    } while (0)

#define STEP_ISR(K, N)                                                          \
ISR(TIMER##N##_COMPA_vect)                                                      \
{                                                                               \
    struct axis_rt *a = &stepper_rt[K];                                         \
    uint8_t t0 = a->tail, c;                                                    \
    uint16_t tk;                                                                \
    if (a->mode == RT_WAIT) {                                                   \
        if (t0 == a->head)                                                      \
            goto stop;                                                          \
        tk = a->tick[t0];                                                       \
        c = a->ctl[t0];                                                         \
        a->tail = (t0 + 1) & RMASK;                                             \
        if (!(c & CTL_WAIT)) {                                                  \
            if (c & CTL_DIR) {                                                  \
                if (c & CTL_DIRLVL) PORTA |= _BV(K); else PORTA &= ~_BV(K);     \
            }                                                                   \
            TCCR##N##A = COM_TOGGLE(N);                                         \
            a->mode = RT_STEP;                                                  \
        }                                                                       \
        tk--;                                                                   \
        PROGRAM(N, tk, 4, if (!(c & CTL_WAIT)) a->late++);                      \
        return;                                                                 \
    }                                                                           \
    /* the falling edge */                                                      \
    uint16_t fall = OCR##N##A + STEP_PULSE_TICKS;                               \
    PROGRAM_FAST(N, fall, 2);                                                   \
    a->executed++;                                                              \
    if (t0 == a->head)                                                          \
        goto stop_after_fall;                                                   \
    tk = a->tick[t0];                                                           \
    c = a->ctl[t0];                                                             \
    a->tail = (t0 + 1) & RMASK;                                                 \
    if (((a->head - t0) & RMASK) == LOW_WATER)                                  \
        wake = 1;               /* the main loop refills now, not at its next tick */ \
    while (!(TIFR##N & _BV(OCF##N##A)))                                         \
        if ((int16_t)(TCNT##N - fall) > 1)                                      \
            PROGRAM_FAST(N, fall, 3);       /* never spin a timer period */     \
    TIFR##N = _BV(OCF##N##A);                                                   \
    if (c) {                                                                    \
        if (c & CTL_WAIT) {                                                     \
            TCCR##N##A = 0;                                                     \
            a->mode = RT_WAIT;                                                  \
            tk--;                                                               \
            PROGRAM_FAST(N, tk, 4);                                             \
            return;                                                             \
        }                                                                       \
        if (c & CTL_DIRLVL) PORTA |= _BV(K); else PORTA &= ~_BV(K);             \
        tk--;                                                                   \
        PROGRAM(N, tk, DIR_SETUP_TICKS, a->late++);                             \
        return;                                                                 \
    }                                                                           \
    tk--;                                                                       \
    PROGRAM(N, tk, 4, a->late++);                                               \
    return;                                                                     \
stop_after_fall:                                                                \
    while (!(TIFR##N & _BV(OCF##N##A)))                                         \
        if ((int16_t)(TCNT##N - fall) > 1)                                      \
            PROGRAM_FAST(N, fall, 3);                                           \
stop:                                                                           \
    TIFR##N = _BV(OCF##N##A);                                                   \
    TCCR##N##A = 0;                                                             \
    TIMSK##N &= ~_BV(OCIE##N##A);                                               \
    a->mode = RT_IDLE;                                                          \
    a->event |= EV_EMPTY;                                                       \
    wake = 1;                                                                   \
}

STEP_ISR(0, 1)
STEP_ISR(1, 3)
STEP_ISR(2, 4)

/* program the first entry of an idle axis (interrupts disabled; the caller
 * checked it is at least START_MARGIN_TICKS ahead) */
#define START(K, N)                                                             \
    do {                                                                        \
        if (c & CTL_WAIT) {                                                     \
            TCCR##N##A = 0;                                                     \
            a->mode = RT_WAIT;                                                  \
        } else {                                                                \
            TCCR##N##A = COM_TOGGLE(N);                                         \
            a->mode = RT_STEP;                                                  \
        }                                                                       \
        OCR##N##A = tk - 1;                                                     \
        TIFR##N = _BV(OCF##N##A);                                               \
        TIMSK##N |= _BV(OCIE##N##A);                                            \
    } while (0)

void board_step_start(uint8_t axis)
{
    struct axis_rt *a = &stepper_rt[axis];
    uint8_t t0 = a->tail;
    if (t0 == a->head)
        return;
    uint16_t tk = a->tick[t0];
    uint8_t c = a->ctl[t0];
    a->tail = (t0 + 1) & RMASK;
    if (c & CTL_DIR)
        board_dir(axis, c & CTL_DIRLVL);
    if (axis == 0)
        START(0, 1);
    else if (axis == 1)
        START(1, 3);
    else
        START(2, 4);
}

#define CANCEL(N)                                                               \
    do {                                                                        \
        if (a->mode == RT_STEP && (TIFR##N & _BV(OCF##N##A)))                   \
            return 1;                                                           \
        TCCR##N##A = 0;                                                         \
        if (a->mode == RT_STEP && (TIFR##N & _BV(OCF##N##A))) {                 \
            TCCR##N##A = COM_TOGGLE(N); /* rose just now: the ISR ends it */    \
            return 1;                                                           \
        }                                                                       \
        TIMSK##N &= ~_BV(OCIE##N##A);                                           \
    } while (0)

uint8_t board_step_cancel(uint8_t axis)
{
    struct axis_rt *a = &stepper_rt[axis];
    a->head = a->tail;          /* a pending pulse's interrupt then finds nothing more */
    if (a->mode == RT_IDLE)
        return 0;
    if (axis == 0)
        CANCEL(1);
    else if (axis == 1)
        CANCEL(3);
    else
        CANCEL(4);
    a->mode = RT_IDLE;
    a->event |= EV_EMPTY;
    return 0;
}

/* ------------------------------------------------------------ init, idle */

void board_idle(void)
{
    static uint32_t seen_ms;
    cli();
    while (rx_head == rx_tail && millis == seen_ms && !wake) {
        sleep_enable();
        sei();
        sleep_cpu();            /* any interrupt wakes; the step interrupts come back here */
        sleep_disable();
        cli();
    }
    seen_ms = millis;
    sei();
}

uint8_t board_wake_take(void)
{
    uint8_t s = SREG;
    cli();
    uint8_t w = wake;
    wake = 0;
    SREG = s;
    return w;
}

void board_init(void)
{
    /* outputs low before they are driven */
    PORTB &= ~(_BV(PB5) | _BV(PB7));
    DDRB |= _BV(PB5) | _BV(PB7);
    PORTE &= ~_BV(PE3);
    DDRE |= _BV(PE3);
    PORTH &= ~_BV(PH3);
    DDRH |= _BV(PH3);
    PORTA &= ~0x07;
    DDRA |= 0x07;
    PORTC = (PORTC & ~0x07) | (ENABLE_ACTIVE_HIGH ? 0 : 0x07);
    DDRC |= 0x07;
    /* estop: input with pull-up, interrupt on the falling edge */
    DDRE &= ~_BV(PE4);
    PORTE |= _BV(PE4);
    EICRB = (EICRB & ~(_BV(ISC40) | _BV(ISC41))) | _BV(ISC41);
    EIFR = _BV(INTF4);
    EIMSK |= _BV(INT4);

    /* UART0 115200 8N1, interrupt driven */
    /* U2X before UBRR: the chip does not care, but simavr derives its byte
     * time when UBRR is written and would otherwise run the receiver at half
     * speed (its 64-byte FIFO then overflows on frames above ~116 bytes) */
    UCSR0A = _BV(U2X0);
    UBRR0H = 0;
    UBRR0L = BAUD_UBRR;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);

    /* initial clock (EEPROM "CK" + high half): lets a simulation start near the wrap */
    if (eeprom_read_byte((uint8_t *)0) == 'C' && eeprom_read_byte((uint8_t *)1) == 'K')
        tick_base = (uint32_t)(eeprom_read_byte((uint8_t *)2) | ((uint16_t)eeprom_read_byte((uint8_t *)3) << 8)) << 16;

    /* timers 1, 3, 4 (steps) and 5 (millisecond tick): normal mode, clk/8, started together */
    GTCCR = _BV(TSM) | _BV(PSRSYNC);
    TCCR1A = TCCR3A = TCCR4A = TCCR5A = 0;
    TCNT1 = TCNT3 = TCNT4 = TCNT5 = 0;
    TIFR1 = TIFR3 = TIFR4 = TIFR5 = 0xFF;
    TCCR1B = _BV(CS11);
    TCCR3B = _BV(CS31);
    TCCR4B = _BV(CS41);
    TCCR5B = _BV(CS51);
    GTCCR = 0;
    OCR5A = MS_TICKS - 1;
    TIMSK5 = _BV(OCIE5A);
    set_sleep_mode(SLEEP_MODE_IDLE);
}
