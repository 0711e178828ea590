// SAMD21 hardware watchdog (PITFALLS: a blocking WiFi call can hang the board). The
// status task kicks it only when the control and comms tasks have both checked in since
// the last kick, so a hung task resets the board within ~2 s.
//
// The register code needs the SAMD21 device headers, which the stand-in type check does
// not have: under AMB_STANDIN_TYPECHECK only the check-in logic is compiled.
#include <Arduino.h>

#include "hal_shared.h"

namespace amb_hal {

namespace {
volatile uint8_t g_alive = 0;
constexpr uint8_t kAllAlive = kAliveControl | kAliveComms;
}  // namespace

void watchdog_alive(uint8_t who) { g_alive = uint8_t(g_alive | who); }

#if defined(AMB_STANDIN_TYPECHECK)
void watchdog_start() {}
static void watchdog_clear() {}
#else
void watchdog_start() {
  // GCLK2 = OSCULP32K / 2^(4+1) = 1.024 kHz feeds the WDT; 2048 cycles = 2 s timeout.
  GCLK->GENDIV.reg = GCLK_GENDIV_ID(2) | GCLK_GENDIV_DIV(4);
  GCLK->GENCTRL.reg =
      GCLK_GENCTRL_ID(2) | GCLK_GENCTRL_GENEN | GCLK_GENCTRL_SRC_OSCULP32K | GCLK_GENCTRL_DIVSEL;
  while (GCLK->STATUS.bit.SYNCBUSY) {
  }
  GCLK->CLKCTRL.reg = GCLK_CLKCTRL_ID_WDT | GCLK_CLKCTRL_CLKEN | GCLK_CLKCTRL_GEN_GCLK2;
  WDT->CONFIG.reg = WDT_CONFIG_PER_2K;
  WDT->CTRL.reg = WDT_CTRL_ENABLE;
  while (WDT->STATUS.bit.SYNCBUSY) {
  }
}
static void watchdog_clear() {
  if (!WDT->STATUS.bit.SYNCBUSY) WDT->CLEAR.reg = WDT_CLEAR_CLEAR_KEY;
}
#endif

void watchdog_kick_if_alive() {
  if ((g_alive & kAllAlive) != kAllAlive) return;
  g_alive = 0;
  watchdog_clear();
}

}  // namespace amb_hal
