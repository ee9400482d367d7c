/* main.c - motor node main loop: handle what the receive interrupt decoded, then sleep. */
#include "hal.h"
#include "node.h"

int main(void)
{
    hal_init();
    node_init();
    for (;;) {
        hal_wdt_kick();
        node_poll();
        hal_idle_unless(&node_pending);
    }
}
