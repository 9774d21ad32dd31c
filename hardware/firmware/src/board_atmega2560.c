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
 * Timers 1, 3 and 4 run in normal mode at 16 MHz / 8 = 2 MHz, started
 * together (GTCCR TSM/PSRSYNC), so TCNT1 = TCNT3 = TCNT4 is the low half of
 * the board clock; Timer1 overflows count the high half.  Each STEP pin is
 * driven by its timer's output-compare unit in toggle mode: the rising edge
 * is made by the hardware on the tick the segment names (OCRnA = tick - 1
 * matches one timer clock before, the pin toggles as TCNT reaches the tick);
 * the interrupt then programs the falling edge STEP_PULSE_TICKS later, waits
 * for it and programs the next rising edge.  Timer1 channel B gives the
 * millisecond tick.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include "avr_mcu_section.h"
#include "board.h"
#include "config.h"
#include "stepper_rt.h"

AVR_MCU(16000000, "atmega2560");

#define BAUD_UBRR 16            /* U2X: 16 MHz / (8 * (16 + 1)) = 117 647 baud (-2.1 %: the Arduino setting) */
#define MS_TICKS 2000
#define FAR 0x8000u             /* a rising edge further than this is reached through waits */
#define WAIT_STEP 0x4000u

static volatile uint16_t clock_hi;
static volatile uint32_t millis;
static volatile uint8_t rx_buf[256], tx_buf[256];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint32_t rx_overruns;
static volatile uint8_t estop_edge;

/* ------------------------------------------------------------ clock */

uint32_t board_clock(void)
{
    uint8_t s = SREG;
    cli();
    uint16_t lo = TCNT1;
    uint16_t hi = clock_hi;
    if ((TIFR1 & _BV(TOV1)) && lo < 0x8000)
        hi++;
    SREG = s;
    return ((uint32_t)hi << 16) | lo;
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

ISR(TIMER1_OVF_vect) { clock_hi++; }

ISR(TIMER1_COMPB_vect)
{
    OCR1B += MS_TICKS;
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

void board_uart_put(uint8_t b)
{
    uint8_t h = tx_head;
    while ((uint8_t)(h + 1) == tx_tail)
        board_idle();           /* the UDRE interrupt makes room */
    tx_buf[h] = b;
    tx_head = h + 1;
    UCSR0B |= _BV(UDRIE0);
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
    for (uint8_t k = 0; k < 3; k++)
        board_step_cancel(k);
}

/* ------------------------------------------------------------ steps */

#define COM_TOGGLE(N) _BV(COM##N##A0)

/* The step interrupt of axis K on timer N (see the file comment). */
#define STEP_ISR(K, N)                                                          \
ISR(TIMER##N##_COMPA_vect)                                                      \
{                                                                               \
    struct axis_rt *a = &stepper_rt[K];                                         \
    if (a->mode == RT_WAIT) {                                                   \
        uint32_t ref = a->wait_ref + WAIT_STEP;                                 \
        a->wait_ref = ref;                                                      \
        if (a->next - ref < FAR) {                                              \
            OCR##N##A = (uint16_t)a->next - 1;                                  \
            TCCR##N##A = COM_TOGGLE(N);                                         \
            a->mode = RT_STEP;                                                  \
        } else {                                                                \
            OCR##N##A = (uint16_t)ref + (WAIT_STEP - 1);                        \
        }                                                                       \
        return;                                                                 \
    }                                                                           \
    uint32_t rise = a->next;                                                    \
    uint16_t t = (uint16_t)rise + (STEP_PULSE_TICKS - 1);                       \
    uint16_t now = TCNT##N;                                                     \
    if ((int16_t)(t - now) < 3)                                                 \
        t = now + 3;                                                            \
    OCR##N##A = t;                                                              \
    uint8_t r = stepper_rt_after_step(a);                                       \
    while (!(TIFR##N & _BV(OCF##N##A)))                                         \
        ;                                                                       \
    TIFR##N = _BV(OCF##N##A);                                                   \
    if (r == RT_END) {                                                          \
        TCCR##N##A = 0;                                                         \
        TIMSK##N &= ~_BV(OCIE##N##A);                                           \
        a->mode = RT_IDLE;                                                      \
        return;                                                                 \
    }                                                                           \
    uint16_t lead = 3;                                                          \
    if (r == RT_DIR) {                                                          \
        if (a->flags & SEG_DIRPIN) PORTA |= _BV(K); else PORTA &= ~_BV(K);      \
        lead = DIR_SETUP_TICKS;                                                 \
    }                                                                           \
    if (a->next - rise < FAR) {                                                 \
        t = (uint16_t)a->next - 1;                                              \
        now = TCNT##N;                                                          \
        if ((int16_t)(t - now) < (int16_t)lead) {                               \
            t = now + lead;                                                     \
            a->late++;                                                          \
        }                                                                       \
        OCR##N##A = t;                                                          \
    } else {                                                                    \
        TCCR##N##A = 0;                                                         \
        a->wait_ref = rise;                                                     \
        a->mode = RT_WAIT;                                                      \
        OCR##N##A = (uint16_t)rise + (WAIT_STEP - 1);                           \
    }                                                                           \
}

STEP_ISR(0, 1)
STEP_ISR(1, 3)
STEP_ISR(2, 4)

#define START(K, N)                                                             \
    do {                                                                        \
        if (a->next - now < FAR) {                                              \
            OCR##N##A = (uint16_t)a->next - 1;                                  \
            TCCR##N##A = COM_TOGGLE(N);                                         \
            a->mode = RT_STEP;                                                  \
        } else {                                                                \
            TCCR##N##A = 0;                                                     \
            a->wait_ref = now;                                                  \
            OCR##N##A = (uint16_t)now + (WAIT_STEP - 1);                        \
            a->mode = RT_WAIT;                                                  \
        }                                                                       \
        TIFR##N = _BV(OCF##N##A);                                               \
        TIMSK##N |= _BV(OCIE##N##A);                                            \
    } while (0)

void board_step_start(uint8_t axis)
{
    struct axis_rt *a = &stepper_rt[axis];
    uint32_t now = board_clock();
    board_dir(axis, a->flags & SEG_DIRPIN);
    a->halt = 0;
    if (axis == 0)
        START(0, 1);
    else if (axis == 1)
        START(1, 3);
    else
        START(2, 4);
}

#define CANCEL(N)                                                               \
    do {                                                                        \
        if (a->mode == RT_STEP && (TIFR##N & _BV(OCF##N##A))) {                 \
            a->halt = 1;                                                        \
            return 1;                                                           \
        }                                                                       \
        TCCR##N##A = 0;                                                         \
        if (a->mode == RT_STEP && (TIFR##N & _BV(OCF##N##A))) {                 \
            TCCR##N##A = COM_TOGGLE(N); /* rose just now: the ISR ends it */    \
            a->halt = 1;                                                        \
            return 1;                                                           \
        }                                                                       \
        TIMSK##N &= ~_BV(OCIE##N##A);                                           \
    } while (0)

uint8_t board_step_cancel(uint8_t axis)
{
    struct axis_rt *a = &stepper_rt[axis];
    if (a->mode == RT_IDLE)
        return 0;
    if (axis == 0)
        CANCEL(1);
    else if (axis == 1)
        CANCEL(3);
    else
        CANCEL(4);
    a->mode = RT_IDLE;
    stepper_rt_finish(a);
    return 0;
}

/* ------------------------------------------------------------ init, idle */

void board_idle(void)
{
    cli();
    if (rx_head == rx_tail) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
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
    UBRR0H = 0;
    UBRR0L = BAUD_UBRR;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);

    /* initial clock (EEPROM "CK" + high half): lets a simulation start near the wrap */
    if (eeprom_read_byte((uint8_t *)0) == 'C' && eeprom_read_byte((uint8_t *)1) == 'K')
        clock_hi = eeprom_read_byte((uint8_t *)2) | ((uint16_t)eeprom_read_byte((uint8_t *)3) << 8);

    /* timers 1, 3, 4: normal mode, clk/8, started together */
    GTCCR = _BV(TSM) | _BV(PSRSYNC);
    TCCR1A = TCCR3A = TCCR4A = 0;
    TCNT1 = TCNT3 = TCNT4 = 0;
    TIFR1 = 0xFF;
    TIFR3 = 0xFF;
    TIFR4 = 0xFF;
    TIMSK1 = _BV(TOIE1) | _BV(OCIE1B);
    TCCR1B = _BV(CS11);
    TCCR3B = _BV(CS31);
    TCCR4B = _BV(CS41);
    GTCCR = 0;
    OCR1B = MS_TICKS - 1;
    set_sleep_mode(SLEEP_MODE_IDLE);
}
