static float rdf(void) { union { float f; uint8_t b[4]; } u; uint8_t i;
  for (i = 0; i < 4; ++i) u.b[i] = GPIOR2; return u.f; }
static void wrf(float x) { union { float f; uint8_t b[4]; } u; uint8_t i; u.f = x;
  for (i = 0; i < 4; ++i) GPIOR1 = u.b[i]; }