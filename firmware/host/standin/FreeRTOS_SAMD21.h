// STAND-IN for type checking only (see README.md): the FreeRTOS calls the HAL makes.
#pragma once
#include <stdint.h>

typedef void* TaskHandle_t;
typedef void* SemaphoreHandle_t;
typedef uint32_t TickType_t;
typedef long BaseType_t;
typedef unsigned long UBaseType_t;
typedef void (*TaskFunction_t)(void*);
#define pdPASS 1
#define pdTRUE 1
#define portMAX_DELAY ((TickType_t)0xffffffffUL)
#define tskIDLE_PRIORITY ((UBaseType_t)0U)
#define pdMS_TO_TICKS(ms) ((TickType_t)(ms))
#define taskENTER_CRITICAL() vPortEnterCritical()
#define taskEXIT_CRITICAL() vPortExitCritical()

extern "C" {
BaseType_t xTaskCreate(TaskFunction_t code, const char* name, uint16_t stack_words, void* param,
                       UBaseType_t priority, TaskHandle_t* handle);
void vTaskStartScheduler(void);
void vTaskDelayUntil(TickType_t* previous_wake, TickType_t increment);
void vTaskDelay(TickType_t ticks);
TickType_t xTaskGetTickCount(void);
SemaphoreHandle_t xSemaphoreCreateMutex(void);
BaseType_t xSemaphoreTake(SemaphoreHandle_t s, TickType_t wait);
BaseType_t xSemaphoreGive(SemaphoreHandle_t s);
void vPortEnterCritical(void);
void vPortExitCritical(void);
void vSetErrorLed(uint8_t pin, uint8_t active_state);
}
class Stream;
void vSetErrorSerial(Stream* serial);
