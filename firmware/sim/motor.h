/*
 * motor.h - DC motor + gearbox + single-joint inertia, driven by a sign-magnitude
 * H-bridge, with a quadrature encoder on the motor shaft and a Hall current sensor.
 *
 * Every number is an *assumed* plausible value for an ANAT joint module (the paper
 * gives none); firmware/README.md lists them.
 */
#ifndef ANAT_SIM_MOTOR_H
#define ANAT_SIM_MOTOR_H

#include <stdint.h>

typedef struct {
    double v_supply;   /* V, H-bridge supply */
    double r;          /* ohm, armature resistance */
    double l;          /* H, armature inductance */
    double kt;         /* N m / A (= back-EMF constant in V s / rad) */
    double gear;       /* motor turns per joint turn */
    double j_rotor;    /* kg m^2, rotor (motor side) */
    double j_load;     /* kg m^2, link + payload about the joint axis */
    double b_joint;    /* N m s / rad, viscous friction at the joint */
    double fc_joint;   /* N m, Coulomb friction at the joint */
    int lines;         /* encoder lines per motor turn (4 * lines quadrature states) */
    double sense_v0;   /* V, current sensor output at 0 A */
    double sense_k;    /* V / A, current sensor sensitivity */
    double sense_noise; /* V rms, sensor + ADC noise */
} motor_params_t;

typedef struct {
    double q;      /* rad, joint angle */
    double qd;     /* rad / s, joint velocity */
    double i;      /* A, armature current */
    double v;      /* V, mean terminal voltage applied in the last step */
} motor_state_t;

void motor_default_params(motor_params_t *p);
/* Total inertia seen at the joint: j_load + gear^2 j_rotor. */
double motor_joint_inertia(const motor_params_t *p);
/* Advance by dt seconds. duty in [-1, 1] (sign = direction pin), enabled = bridge EN pin. */
void motor_step(const motor_params_t *p, motor_state_t *s, double duty, int enabled, double dt);
/* Quadrature state index of the motor shaft (4 * lines per motor turn), floor. */
int64_t motor_quad_index(const motor_params_t *p, const motor_state_t *s);
/* Sensor output in millivolts (clamped to 0..5000), noise from a caller-supplied N(0,1). */
uint32_t motor_sense_mv(const motor_params_t *p, const motor_state_t *s, double gauss);

#endif
