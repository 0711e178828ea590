// STAND-IN for type checking only (see README.md).
#pragma once
#include <stdint.h>

class Servo {
 public:
  Servo();
  uint8_t attach(int pin);
  void detach();
  void writeMicroseconds(int value);
  bool attached();
};
