/* simavr harness of flyinghand_sym: runs an ATmega2560 firmware in simavr and measures it.
 *
 * Bench mode (default): the firmware reads its input bytes from GPIOR2 (this harness answers each read
 * with the next byte of stdin), writes 1 to GPIOR0 just before a call and 2 just after it, and writes
 * its result bytes to GPIOR1. For every call the harness prints one line:
 *   call <n> cycles <cycles between the markers> stack <peak stack bytes in the call> out <hex bytes>
 * UART mode (--uart): runs for --cycles N cycles, feeds the ADC channels given with --adc CH=MILLIVOLTS,
 * and copies UART0 output to stdout. --rx FILE feeds UART0's receiver: one line per burst, "<cycle> <hex
 * bytes>", each burst's bytes queued from that cycle on, in order, as simavr's receive FIFO takes them
 * (its XON / XOFF), which hands them to the firmware at the baud rate the firmware set. --ticks FILE writes
 * one line "<cycle> <cycles> <GPIOR1>" per tick the firmware marks (1 then 2 written to GPIOR0; GPIOR1 as
 * the firmware left it at the end marker).
 */
#define _POSIX_C_SOURCE 200809L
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

/* UART mode: the receiver's bursts and the tick markers */
static unsigned long long *rx_at;   /* cycle from which burst k may be sent */
static unsigned char *rx_bytes;     /* all bursts' bytes, in order */
static size_t *rx_end;              /* end of burst k in rx_bytes */
static size_t rx_n, rx_k, rx_pos;
static int rx_xon = 1;
static FILE *ticks;
static avr_cycle_count_t tick_start;
static int in_tick;

static void uart_xon(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; rx_xon = 1; }
static void uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; rx_xon = 0; }

static void tick_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR0_ADDR] = v;
  if (v == 1) { tick_start = avr->cycle; in_tick = 1; }
  else if (v == 2 && in_tick) {
    in_tick = 0;
    fprintf(ticks, "%llu %llu %u\n", (unsigned long long)tick_start, (unsigned long long)(avr->cycle - tick_start),
            (unsigned)avr->data[GPIOR1_ADDR]);
  }
}

static int read_rx(const char *path) {
  FILE *fp = fopen(path, "r");
  if (!fp) return -1;
  size_t cap = 256, bcap = 4096, nb = 0, lcap = 0;
  rx_at = malloc(cap * sizeof *rx_at); rx_end = malloc(cap * sizeof *rx_end); rx_bytes = malloc(bcap);
  char *line = NULL;
  ssize_t got;
  while ((got = getline(&line, &lcap, fp)) > 0) {
    unsigned long long at;
    int off = 0;
    if (sscanf(line, "%llu %n", &at, &off) != 1) { free(line); fclose(fp); return -1; }
    const char *hex = line + off;
    size_t len = strcspn(hex, "\r\n");
    if (len == 0 || len % 2) { free(line); fclose(fp); return -1; }
    if (rx_n == cap) { cap *= 2; rx_at = realloc(rx_at, cap * sizeof *rx_at); rx_end = realloc(rx_end, cap * sizeof *rx_end); }
    while (nb + len / 2 > bcap) rx_bytes = realloc(rx_bytes, bcap *= 2);
    for (size_t i = 0; i < len; i += 2) {
      unsigned b;
      if (sscanf(hex + i, "%2x", &b) != 1) { free(line); fclose(fp); return -1; }
      rx_bytes[nb++] = (unsigned char)b;
    }
    rx_at[rx_n] = at;
    rx_end[rx_n++] = nb;
  }
  free(line);
  fclose(fp);
  return 0;
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  putchar((int)(value & 0xFF));
}

int main(int argc, char **argv) {
  const char *fw = NULL, *rx_path = NULL, *ticks_path = NULL;
  int uart = 0, n_adc = 0, i;
  unsigned long long max_cycles = 0;
  int adc_ch[16];
  unsigned adc_mv[16];
  for (i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--uart")) uart = 1;
    else if (!strcmp(argv[i], "--cycles") && i + 1 < argc) max_cycles = strtoull(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "--rx") && i + 1 < argc) rx_path = argv[++i];
    else if (!strcmp(argv[i], "--ticks") && i + 1 < argc) ticks_path = argv[++i];
    else if (!strcmp(argv[i], "--adc") && i + 1 < argc && n_adc < 16) {
      if (sscanf(argv[++i], "%d=%u", &adc_ch[n_adc], &adc_mv[n_adc]) != 2) { fprintf(stderr, "bad --adc\n"); return 2; }
      n_adc++;
    } else fw = argv[i];
  }
  if (!fw) {
    fprintf(stderr, "usage: %s [--uart --cycles N --adc CH=MV --rx FILE --ticks FILE] firmware.elf < input\n", argv[0]);
    return 2;
  }
  if (rx_path && read_rx(rx_path) != 0) { fprintf(stderr, "cannot read --rx %s (lines: cycle hexbytes)\n", rx_path); return 2; }
  if (ticks_path && !(ticks = fopen(ticks_path, "w"))) { fprintf(stderr, "cannot write --ticks %s\n", ticks_path); return 2; }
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
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff, NULL);
    if (ticks) avr_register_io_write(avr, GPIOR0_ADDR, tick_write, NULL);
    for (i = 0; i < n_adc; ++i)
      avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + adc_ch[i]), adc_mv[i]);
  }
  int state = cpu_Running;
  while (state != cpu_Done && state != cpu_Crashed) {
    state = avr_run(avr);
    /* UART0's receiver: the next burst's bytes once its cycle has come, while the FIFO takes them */
    while (rx_k < rx_n && rx_xon && avr->cycle >= rx_at[rx_k]) {
      avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), rx_bytes[rx_pos++]);
      if (rx_pos >= rx_end[rx_k]) rx_k++;
    }
    if (in_call) {
      unsigned sp = sp_get(avr);
      if (sp < sp_min) sp_min = sp;
    }
    if (max_cycles && avr->cycle >= max_cycles) break;
  }
  if (pending_line) printf("\n");
  fflush(stdout);
  if (ticks) fclose(ticks);
  if (rx_k < rx_n) fprintf(stderr, "rx: %zu of %zu bursts sent when the run ended\n", rx_k, rx_n);
  if (state == cpu_Crashed) { fprintf(stderr, "firmware crashed at cycle %llu\n", (unsigned long long)avr->cycle); return 3; }
  return 0;
}
