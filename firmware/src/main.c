/* main.c - motor node main loop: bytes from the UART ring into the node logic, then sleep. */
#include "hal.h"
#include "node.h"

int main(void)
{
    hal_init();
    node_init();
    for (;;) {
        hal_wdt_kick();
        int16_t c;
        while ((c = hal_uart_getc()) >= 0)
            node_rx_byte((uint8_t)c);
        node_poll();
        hal_idle();
    }
}
