/*
 * motor_fmu.h -- the roles of the variables of the motor FMUs (DCServoMotor, InductionMotor).
 *
 * The builder writes each FMU's table (tc_model_def.c) with these roles; motor_fmu.c maps them
 * onto the pure functions of motors.h.  Parameters and outputs are indexed by their position
 * among the FMU's parameters / outputs, which is the field order of TcDcParams / TcImParams and
 * TcDcOutputs / TcImOutputs.
 */
#ifndef TC_MOTOR_FMU_H
#define TC_MOTOR_FMU_H

enum { TC_KIND_DC = 10, TC_KIND_IM = 11 };

enum {
    TC_R_M_IN_W0 = 60,   /* measured rotor speed */
    TC_R_M_IN_WREF,      /* reference speed (DC, profile = input) */
    TC_R_M_PARAM,        /* index: field of the parameter struct */
    TC_R_M_OUT,          /* index: field of the output struct */
    TC_R_M_STATE,        /* local: state entry `index` (the DC integrator z) */
    TC_R_M_DER           /* local: derivative of state `index` */
};

#endif
