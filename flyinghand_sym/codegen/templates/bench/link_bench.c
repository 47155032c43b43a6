/* flyinghand_sym link bench firmware: frames from GPIOR2, markers on GPIOR0, results to GPIOR1. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
#include "fh_link.h"

static fh_link_rx rx;
static uint8_t buf[FH_LINK_MAX_FRAME + 8];
static uint8_t out[FH_LINK_MAX_FRAME];

int main(void) {
  fh_link_rx_init(&rx, 1);  /* the challenge the tests' session frames carry first */
  for (;;) {
    uint8_t cmd = GPIOR2;   /* 1: a frame follows (length, bytes incl. its 0x00); 0xFF: stop */
    if (cmd != 1) break;
    uint8_t n = GPIOR2;
    for (uint8_t i = 0; i < n; ++i) buf[i] = GPIOR2;
    int r = 0;
    GPIOR0 = 1;
    for (uint8_t i = 0; i < n; ++i) { int k = fh_link_push(&rx, buf[i]); if (k) r = k; }
    GPIOR0 = 2;
    GPIOR1 = (uint8_t)r;
    if (r == 1) {
      size_t m = fh_link_encode(rx.hdr.id, rx.hdr.session, rx.hdr.seq, rx.hdr.t_us, &rx.msg, out);
      for (size_t i = 0; i < m; ++i) GPIOR1 = out[i];
    } else {
      for (uint8_t i = 0; i < FH_LINK_REASONS; ++i) GPIOR1 = (uint8_t)rx.rejected[i];
    }
  }
  cli();
  sleep_enable();
  sleep_cpu();
  return 0;
}
