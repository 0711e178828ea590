// Cross-compile size probe: references every public entry point of the core so that
// --gc-sections keeps exactly what the sketch links. The static Core is the core's RAM.
#include "core.h"

static amb::Core g_core;
static uint8_t g_buf[320];
volatile uint32_t g_sink;

extern "C" void amb_size_entry(void) {
  g_core.init(0);
  g_core.set_measured(2000, 2000, true, true, 11.1f);
  g_core.deliver(amb::kPortUdp, g_buf, sizeof g_buf, 1, 1000);
  g_core.deliver(amb::kPortLegacy, g_buf, sizeof g_buf, 0, 2000);
  g_core.advance_to(3000);
  const amb::Outputs o = g_core.outputs();
  uint8_t kind;
  uint64_t peer;
  g_sink = uint32_t(o.left_goal_counts) + g_core.led() +
           uint32_t(g_core.pop_outgoing(&kind, &peer, g_buf, sizeof g_buf));
  g_core.report_fatal(amb::kFatalStackOverflow);
  g_core.set_ap_up(true);
  g_core.legacy_disconnected();
  for (;;) {
  }
}
