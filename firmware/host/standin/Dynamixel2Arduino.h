// STAND-IN for type checking only (see README.md): the Dynamixel2Arduino calls the HAL makes.
#pragma once
#include <Arduino.h>
#include <stdint.h>

enum OperatingMode { OP_CURRENT = 0, OP_VELOCITY = 1, OP_POSITION = 3, OP_EXTENDED_POSITION = 4 };
enum ParamUnit { UNIT_RAW = 0, UNIT_RATIO, UNIT_RPM, UNIT_DEGREE, UNIT_MILLI_AMPERE };
namespace ControlTableItem {
enum ControlTableItemIndex {
  BAUD_RATE = 8,
  RETURN_DELAY_TIME = 9,
  MAX_POSITION_LIMIT = 48,
  MIN_POSITION_LIMIT = 52,
  TORQUE_ENABLE = 64,
  GOAL_POSITION = 116,
  PRESENT_POSITION = 132,
  PRESENT_INPUT_VOLTAGE = 144,
};
}

class Dynamixel2Arduino {
 public:
  Dynamixel2Arduino(HardwareSerial& port, int dir_pin = -1);
  void begin(unsigned long baud = 57600);
  bool setPortProtocolVersion(float version);
  bool ping(uint8_t id = 0xFE);
  bool torqueOn(uint8_t id);
  bool torqueOff(uint8_t id);
  bool setOperatingMode(uint8_t id, uint8_t mode);
  bool setGoalPosition(uint8_t id, float value, uint8_t unit = UNIT_RAW);
  float getPresentPosition(uint8_t id, uint8_t unit = UNIT_RAW);
  bool writeControlTableItem(uint8_t item_idx, uint8_t id, int32_t data, uint32_t timeout = 100);
  int32_t readControlTableItem(uint8_t item_idx, uint8_t id, uint32_t timeout = 100);
  uint8_t getLastLibErrCode() const;
};
