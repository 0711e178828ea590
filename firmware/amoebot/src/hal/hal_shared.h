// State shared by the HAL tasks: the core and the mutex that serialises access to it.
#pragma once
#include <FreeRTOS_SAMD21.h>
#include <stdint.h>

#include "../core/core.h"

namespace amb_hal {

extern amb::Core g_core;
extern SemaphoreHandle_t g_core_mutex;

// Robot clock in microseconds since boot: micros() widened to 64 bits (it wraps every
// 71.6 minutes). Call at least once per wrap; the control task does, at 100 Hz.
uint64_t now_us();

// Hold the core for the duration of a scope.
class CoreLock {
 public:
  CoreLock() { xSemaphoreTake(g_core_mutex, portMAX_DELAY); }
  ~CoreLock() { xSemaphoreGive(g_core_mutex); }
  CoreLock(const CoreLock&) = delete;
  CoreLock& operator=(const CoreLock&) = delete;
};

// Watchdog (hal_watchdog.cpp): tasks check in, the status task kicks when all did.
constexpr uint8_t kAliveControl = 1;
constexpr uint8_t kAliveComms = 2;
void watchdog_start();
void watchdog_alive(uint8_t who);
void watchdog_kick_if_alive();

// Task bodies (hal_actuators.cpp, hal_wifi.cpp)
void actuators_setup();
void control_task(void* arg);
bool wifi_setup();
void comms_task(void* arg);

// Board pins and rates (MKR WiFi 1010 + Dynamixel MKR shield; ROBOT.md)
constexpr int kLedPin = 6;                // LED_BUILTIN on the MKR WiFi 1010 (deck LED)
constexpr int kActuatorPin = 18;          // A4: the L12's RC signal
constexpr uint32_t kDxlBaud = 1000000;    // set explicitly on the servos (PITFALLS)
constexpr uint32_t kUdpReadsPerCycle = 4;  // bounded drain per comms cycle (PITFALLS)

}  // namespace amb_hal
