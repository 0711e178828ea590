// Hardware abstraction of the AmoeBot firmware: the only code that includes Arduino,
// WiFiNINA, Dynamixel2Arduino/DynamixelShield, Servo or FreeRTOS headers. It owns the
// board and feeds the portable core (../core) with packets, time and measurements.
//
// Tasks (FreeRTOS_SAMD21, stack sizes in 32-bit words, priorities high to low):
//   control  100 Hz  read servos, advance the core, write servo goals and the RC pulse
//   comms    200 Hz  every WiFi call: drain UDP (bounded), TCP port 80, send outgoing
//   status    20 Hz  deck LED from the core; kicks the SAMD21 watchdog (2 s) only when
//                    control and comms both checked in since the last kick
// Telemetry (10 Hz) is produced by the core's control ticks and sent by comms.
#pragma once
#include <stdint.h>

namespace amb_hal {
void start();  // setup(): hardware, core, tasks, scheduler (does not return)
void idle();   // loop(): FreeRTOS idle hook
}  // namespace amb_hal
