// STAND-IN for type checking only (see README.md).
#pragma once
#include <Dynamixel2Arduino.h>

class DynamixelShield : public Dynamixel2Arduino {
 public:
  DynamixelShield();
};
