// STAND-IN for type checking only (see README.md): declarations, no behaviour.
#pragma once
#include <stddef.h>
#include <stdint.h>

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x0
#define OUTPUT 0x1
#define LED_BUILTIN 6
#define A4 18
#define ADC_BATTERY 32

void pinMode(uint32_t pin, uint32_t mode);
void digitalWrite(uint32_t pin, uint32_t value);
int analogRead(uint32_t pin);
unsigned long millis(void);
unsigned long micros(void);
void delay(unsigned long ms);
void noInterrupts(void);
void interrupts(void);

class Print {
 public:
  size_t print(const char*);
  size_t print(int);
  size_t println(const char*);
  size_t println(int);
  size_t println();
  virtual size_t write(uint8_t) = 0;
  virtual size_t write(const uint8_t* buffer, size_t size);
  virtual ~Print() = default;
};
class Stream : public Print {
 public:
  virtual int available() = 0;
  virtual int read() = 0;
  void flush();
};
class HardwareSerial : public Stream {
 public:
  void begin(unsigned long baud);
  int available() override;
  int read() override;
  size_t write(uint8_t) override;
  using Print::write;
};
class Serial_ : public Stream {
 public:
  void begin(unsigned long baud);
  int available() override;
  int read() override;
  size_t write(uint8_t) override;
  using Print::write;
  explicit operator bool();
};
extern Serial_ Serial;
extern HardwareSerial Serial1;

class IPAddress {
 public:
  IPAddress();
  IPAddress(uint8_t a, uint8_t b, uint8_t c, uint8_t d);
  IPAddress(uint32_t address);
  operator uint32_t() const;
};
