// Board start-up, the robot clock, tasks and the status LED.
#include <Arduino.h>
#include <FreeRTOS_SAMD21.h>

#include "hal.h"
#include "hal_shared.h"

namespace amb_hal {

amb::Core g_core;
SemaphoreHandle_t g_core_mutex = nullptr;

namespace {
uint32_t g_last_micros = 0;
uint32_t g_wraps = 0;

void status_task(void*) {
  TickType_t last = xTaskGetTickCount();
  for (;;) {
    bool on;
    {
      CoreLock lock;
      on = g_core.led();
    }
    digitalWrite(kLedPin, on ? HIGH : LOW);
    watchdog_kick_if_alive();
    vTaskDelayUntil(&last, pdMS_TO_TICKS(50));  // never delay() inside a task (PITFALLS)
  }
}
}  // namespace

uint64_t now_us() {
  // Plain interrupt masking, not taskENTER_CRITICAL: this also runs before the scheduler
  // starts, when FreeRTOS' critical-nesting count would leave interrupts off for good.
  noInterrupts();
  const uint32_t m = micros();
  if (m < g_last_micros) ++g_wraps;
  g_last_micros = m;
  const uint64_t t = (uint64_t(g_wraps) << 32) | m;
  interrupts();
  return t;
}

void start() {
  pinMode(kLedPin, OUTPUT);
  Serial.begin(115200);
  // FreeRTOS_SAMD21's own stack-overflow / malloc-failed / assert hooks blink their codes
  // on this pin (docs/firmware.md, protocol.toml [led_codes]).
  vSetErrorLed(kLedPin, HIGH);
  vSetErrorSerial(&Serial);

  g_core.init(now_us());
  g_core_mutex = xSemaphoreCreateMutex();  // before the scheduler, as the port requires
  actuators_setup();
  const bool ap = wifi_setup();
  g_core.set_ap_up(ap);

  // Stacks in 32-bit words; 64-word stacks have crashed (PITFALLS): keep them generous.
  xTaskCreate(control_task, "control", 384, nullptr, tskIDLE_PRIORITY + 3, nullptr);
  xTaskCreate(comms_task, "comms", 512, nullptr, tskIDLE_PRIORITY + 2, nullptr);
  xTaskCreate(status_task, "status", 192, nullptr, tskIDLE_PRIORITY + 1, nullptr);
  watchdog_start();  // after the slow AP start-up, before the tasks run
  vTaskStartScheduler();
  for (;;) {
  }
}

void idle() {}

}  // namespace amb_hal
