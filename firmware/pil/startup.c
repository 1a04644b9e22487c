/* Minimal Cortex-M4F startup for the PIL board: vector table, .data/.bss init, FPU on. */
#include <stdint.h>

extern uint32_t _etext, _sdata, _edata, _sbss, _ebss, _stack_top;
int main(void);
void etc_reset_handler(void);
void etc_fault_handler(void);

typedef struct {
    uint32_t *initial_sp;
    void (*handlers[15])(void); /* reset, NMI, HardFault, ..., PendSV, SysTick */
} etc_vector_table_t;

__attribute__((section(".vectors"), used)) static const etc_vector_table_t etc_vectors = {
    &_stack_top,
    {etc_reset_handler, etc_fault_handler, etc_fault_handler, etc_fault_handler,
     etc_fault_handler, etc_fault_handler, 0, 0, 0, 0, etc_fault_handler, etc_fault_handler, 0,
     etc_fault_handler, etc_fault_handler},
};

void etc_reset_handler(void) {
    uint32_t *src = &_etext, *dst = &_sdata;
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    dst = &_sbss;
    while (dst < &_ebss) {
        *dst = 0u;
        ++dst;
    }
    *cpacr |= 0x00F00000u; /* CP10, CP11 (bits 20..23) full access: the FPU */
    __asm volatile("dsb\n\tisb");
    (void)main();
    for (;;) {
    }
}

void etc_fault_handler(void) {
    for (;;) {
    }
}
