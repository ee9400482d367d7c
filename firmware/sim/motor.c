/* motor.c - see motor.h. */
#include "motor.h"

#include <math.h>

void motor_default_params(motor_params_t *p)
{
    p->v_supply = 12.0;
    p->r = 2.0;
    p->l = 1.0e-3;
    p->kt = 0.025;
    p->gear = 100.0;
    p->j_rotor = 5.0e-6;
    p->j_load = 0.05;
    p->b_joint = 0.05;
    p->fc_joint = 0.10;
    p->lines = 128;
    p->sense_v0 = 2.5;
    p->sense_k = 0.185;
    p->sense_noise = 0.002;
}

double motor_joint_inertia(const motor_params_t *p)
{
    return p->j_load + p->gear * p->gear * p->j_rotor;
}

void motor_step(const motor_params_t *p, motor_state_t *s, double duty, int enabled, double dt)
{
    if (duty > 1.0)
        duty = 1.0;
    if (duty < -1.0)
        duty = -1.0;
    double wm = s->qd * p->gear; /* motor shaft speed */
    double emf = p->kt * wm;
    double v;
    if (enabled) {
        /* sign-magnitude PWM with slow decay: mean terminal voltage is duty * V */
        v = duty * p->v_supply;
        s->i += dt * (v - p->r * s->i - emf) / p->l;
    } else {
        /* all switches off: the current freewheels through the body diodes into the
         * supply (terminal at -sign(i) (V + 2 x 0.7 V)) until it reaches zero, then the
         * winding is open. */
        if (s->i != 0.0) {
            v = (s->i > 0 ? -1.0 : 1.0) * (p->v_supply + 1.4);
            double ni = s->i + dt * (v - p->r * s->i - emf) / p->l;
            if ((ni > 0) != (s->i > 0))
                ni = 0.0;
            s->i = ni;
        } else {
            v = emf; /* open circuit: terminal shows the back-EMF */
        }
    }
    s->v = v;

    double jt = motor_joint_inertia(p);
    double tau_m = p->gear * p->kt * s->i; /* at the joint */
    double tau_drive = tau_m - p->b_joint * s->qd;
    /* Coulomb friction with stiction: a stopped joint stays stopped until the drive
     * torque exceeds fc; a moving one is braked by fc, never reversed by it. */
    if (s->qd == 0.0) {
        if (fabs(tau_drive) <= p->fc_joint)
            return;
        tau_drive -= (tau_drive > 0 ? 1.0 : -1.0) * p->fc_joint;
        s->qd += dt * tau_drive / jt;
    } else {
        double sign = s->qd > 0 ? 1.0 : -1.0;
        double nqd = s->qd + dt * (tau_drive - sign * p->fc_joint) / jt;
        if ((nqd > 0 ? 1.0 : -1.0) != sign || nqd == 0.0)
            nqd = 0.0; /* friction stopped it within the step */
        s->qd = nqd;
    }
    s->q += dt * s->qd;
}

int64_t motor_quad_index(const motor_params_t *p, const motor_state_t *s)
{
    double turns = s->q * p->gear / (2.0 * M_PI);
    return (int64_t)floor(turns * 4.0 * p->lines);
}

uint32_t motor_sense_mv(const motor_params_t *p, const motor_state_t *s, double gauss)
{
    double v = p->sense_v0 + p->sense_k * s->i + p->sense_noise * gauss;
    if (v < 0)
        v = 0;
    if (v > 5.0)
        v = 5.0;
    return (uint32_t)lround(v * 1000.0);
}
