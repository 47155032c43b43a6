/* simavr harness of flyinghand_sym: runs an ATmega2560 firmware in simavr and measures it.
 *
 * Bench mode (default): the firmware reads its input bytes from GPIOR2 (this harness answers each read
 * with the next byte of stdin), writes 1 to GPIOR0 just before a call and 2 just after it, and writes
 * its result bytes to GPIOR1. For every call the harness prints one line:
 *   call <n> cycles <cycles between the markers> stack <peak stack bytes in the call> out <hex bytes>
 * UART mode (--uart): runs for --cycles N cycles, feeds the ADC channels given with --adc CH=MILLIVOLTS,
 * and copies UART0 output to stdout.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>
#include <simavr/avr_uart.h>
#include <simavr/avr_adc.h>

#define GPIOR0_ADDR 0x3E
#define GPIOR1_ADDR 0x4A
#define GPIOR2_ADDR 0x4B
#define SPL_ADDR 0x5D
#define SPH_ADDR 0x5E

static unsigned char *in_buf;
static size_t in_len, in_pos;
static int in_call;
static avr_cycle_count_t t_start;
static unsigned sp_start, sp_min;
static unsigned long n_calls;
static int pending_line;

static unsigned sp_get(avr_t *avr) { return avr->data[SPL_ADDR] | (avr->data[SPH_ADDR] << 8); }

static void marker_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR0_ADDR] = v;
  if (v == 1) {
    if (pending_line) printf("\n");
    t_start = avr->cycle;
    sp_start = sp_min = sp_get(avr);
    in_call = 1;
  } else if (v == 2 && in_call) {
    in_call = 0;
    printf("call %lu cycles %llu stack %u out", n_calls++, (unsigned long long)(avr->cycle - t_start),
           sp_start - sp_min);
    pending_line = 1;
  }
}

static void data_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR1_ADDR] = v;
  printf(" %02x", v);
}

static uint8_t data_read(avr_t *avr, avr_io_addr_t addr, void *param) {
  (void)avr; (void)addr; (void)param;
  return in_pos < in_len ? in_buf[in_pos++] : 0xFF;
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  putchar((int)(value & 0xFF));
}

int main(int argc, char **argv) {
  const char *fw = NULL;
  int uart = 0, n_adc = 0, i;
  unsigned long long max_cycles = 0;
  int adc_ch[16];
  unsigned adc_mv[16];
  for (i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--uart")) uart = 1;
    else if (!strcmp(argv[i], "--cycles") && i + 1 < argc) max_cycles = strtoull(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "--adc") && i + 1 < argc && n_adc < 16) {
      if (sscanf(argv[++i], "%d=%u", &adc_ch[n_adc], &adc_mv[n_adc]) != 2) { fprintf(stderr, "bad --adc\n"); return 2; }
      n_adc++;
    } else fw = argv[i];
  }
  if (!fw) { fprintf(stderr, "usage: %s [--uart --cycles N --adc CH=MV] firmware.elf < input\n", argv[0]); return 2; }
  elf_firmware_t f;
  memset(&f, 0, sizeof f);
  if (elf_read_firmware(fw, &f) != 0) { fprintf(stderr, "cannot read %s\n", fw); return 2; }
  avr_t *avr = avr_make_mcu_by_name("atmega2560");
  if (!avr) { fprintf(stderr, "simavr has no atmega2560\n"); return 2; }
  avr_init(avr);
  avr->frequency = 16000000;
  avr->log = 0;
  avr->vcc = avr->avcc = avr->aref = 5000; /* mV: the Mega 2560 runs at 5 V */
  avr_load_firmware(avr, &f);
  if (!uart) {
    size_t cap = 4096;
    in_buf = malloc(cap);
    for (;;) {
      size_t n = fread(in_buf + in_len, 1, cap - in_len, stdin);
      in_len += n;
      if (n == 0) break;
      if (in_len == cap) in_buf = realloc(in_buf, cap *= 2);
    }
    avr_register_io_write(avr, GPIOR0_ADDR, marker_write, NULL);
    avr_register_io_write(avr, GPIOR1_ADDR, data_write, NULL);
    avr_register_io_read(avr, GPIOR2_ADDR, data_read, NULL);
  } else {
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    for (i = 0; i < n_adc; ++i)
      avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + adc_ch[i]), adc_mv[i]);
  }
  int state = cpu_Running;
  while (state != cpu_Done && state != cpu_Crashed) {
    state = avr_run(avr);
    if (in_call) {
      unsigned sp = sp_get(avr);
      if (sp < sp_min) sp_min = sp;
    }
    if (max_cycles && avr->cycle >= max_cycles) break;
  }
  if (pending_line) printf("\n");
  fflush(stdout);
  if (state == cpu_Crashed) { fprintf(stderr, "firmware crashed at cycle %llu\n", (unsigned long long)avr->cycle); return 3; }
  return 0;
}
