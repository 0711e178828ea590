// Servos (Dynamixel XL430 over the MKR shield, Protocol 2.0, position mode) and the L12
// linear actuator (RC pulse via Servo). The control task runs the core's 100 Hz ticks.
#include <Arduino.h>
#include <DynamixelShield.h>
#include <FreeRTOS_SAMD21.h>
#include <Servo.h>

#include "hal_shared.h"

using namespace ControlTableItem;

namespace amb_hal {

namespace {
constexpr uint32_t kFactoryBaud = 57600;
constexpr int32_t kDxlBaudCode = 3;  // XL430 control table: BAUD_RATE 3 = 1 Mbit/s
DynamixelShield g_dxl;
Servo g_actuator;
bool g_torque_applied = false;

void configure_servo(uint8_t id, int32_t min_counts, int32_t max_counts) {
  g_dxl.torqueOff(id);
  g_dxl.setOperatingMode(id, OP_POSITION);
  // limits written to the servo itself: a wild command cannot pass them
  g_dxl.writeControlTableItem(MIN_POSITION_LIMIT, id, min_counts);
  g_dxl.writeControlTableItem(MAX_POSITION_LIMIT, id, max_counts);
  g_dxl.writeControlTableItem(RETURN_DELAY_TIME, id, 0);  // default 500 us (PITFALLS)
}

// The motor battery (3S LiPo) powers the servos, so the left servo's own input-voltage
// reading (XL430 PRESENT_INPUT_VOLTAGE, 0.1 V units) measures it with no extra wiring.
// Read once a second (every kBatteryEvery control cycles) to keep the bus free.
constexpr uint32_t kBatteryEvery = 100;
float g_battery_v = 0.0f;
uint32_t g_cycle = 0;
float battery_volts() {
  if (g_cycle++ % kBatteryEvery == 0) {
    const int32_t raw = g_dxl.readControlTableItem(PRESENT_INPUT_VOLTAGE, amb::cfg::kLeftId);
    if (g_dxl.getLastLibErrCode() == 0) g_battery_v = 0.1f * float(raw);
  }
  return g_battery_v;
}

void read_servos(int32_t* left, int32_t* right, bool* l_ok, bool* r_ok) {
  const float l = g_dxl.getPresentPosition(amb::cfg::kLeftId);
  *l_ok = g_dxl.getLastLibErrCode() == 0;
  const float r = g_dxl.getPresentPosition(amb::cfg::kRightId);
  *r_ok = g_dxl.getLastLibErrCode() == 0;
  *left = int32_t(l);
  *right = int32_t(r);
}

// XL430s ship at 57600 bit/s: move any servo found there to kDxlBaud once.
void ensure_bus_baud(uint8_t id) {
  g_dxl.begin(kDxlBaud);
  if (g_dxl.ping(id)) return;
  g_dxl.begin(kFactoryBaud);
  if (g_dxl.ping(id)) {
    g_dxl.torqueOff(id);
    g_dxl.writeControlTableItem(BAUD_RATE, id, kDxlBaudCode);
  }
  g_dxl.begin(kDxlBaud);
}

}  // namespace

void actuators_setup() {
  g_dxl.setPortProtocolVersion(2.0f);
  ensure_bus_baud(amb::cfg::kLeftId);
  ensure_bus_baud(amb::cfg::kRightId);
  configure_servo(amb::cfg::kLeftId, amb::cfg::kLeftMinCounts, amb::cfg::kLeftMaxCounts);
  configure_servo(amb::cfg::kRightId, amb::cfg::kRightMinCounts, amb::cfg::kRightMaxCounts);
  int32_t l = 0, r = 0;
  bool l_ok = false, r_ok = false;
  read_servos(&l, &r, &l_ok, &r_ok);
  g_core.set_measured(l, r, l_ok, r_ok, battery_volts());
}

void control_task(void*) {
  TickType_t last = xTaskGetTickCount();
  const TickType_t period = pdMS_TO_TICKS(amb::cfg::kControlPeriodUs / 1000);
  for (;;) {
    int32_t l = 0, r = 0;
    bool l_ok = false, r_ok = false;
    read_servos(&l, &r, &l_ok, &r_ok);
    amb::Outputs o;
    {
      CoreLock lock;
      g_core.set_measured(l, r, l_ok, r_ok, battery_volts());
      g_core.advance_to(now_us());
      o = g_core.outputs();
    }
    if (o.torque_on != g_torque_applied) {
      if (o.torque_on) {
        g_dxl.torqueOn(amb::cfg::kLeftId);
        g_dxl.torqueOn(amb::cfg::kRightId);
        g_actuator.attach(kActuatorPin);
      } else {
        g_dxl.torqueOff(amb::cfg::kLeftId);
        g_dxl.torqueOff(amb::cfg::kRightId);
        g_actuator.detach();  // no pulse: the L12 stays where it is
      }
      g_torque_applied = o.torque_on;
    }
    if (o.torque_on) {
      g_dxl.setGoalPosition(amb::cfg::kLeftId, float(o.left_goal_counts));
      g_dxl.setGoalPosition(amb::cfg::kRightId, float(o.right_goal_counts));
      g_actuator.writeMicroseconds(o.actuator_pulse_us);
    }
    watchdog_alive(kAliveControl);
    vTaskDelayUntil(&last, period);
  }
}

}  // namespace amb_hal
