"""The four-mass FMUs' names and texts, as data (bundled into every FMU; no imports).

``GearTrainTorque`` and ``GearTrainFixedEnd`` are the chain FMUs of
:meth:`torsionchain.fmu.spec.TrainSpec.four_mass` (the paper's train: shaft ``l01``, mesh ``l12``,
shaft ``l23`` between the bodies ``b0..b3``).  Their variables keep the names, texts and value
references they had before any train FMU existed (users' SSP files and scripts point at them): the
variable table of :mod:`.train` generates a train's names and texts, and this table says what
each is called in the four-mass FMUs.  A variable missing here keeps its generated name and text.
"""

#: the FMU's model name of each variant
MODELS = {"Torque": "GearTrainTorque", "FixedEnd": "GearTrainFixedEnd"}

#: the FMU's description of each variant
DESCRIPTIONS = {
    "Torque": "Geared drive with elastic links (Semenov & Semenova), free chain (eq 11): rotor, "
              "gear pair, actuating element; torque-driven (M0, Mc); exact zero-order-hold steps",
    "FixedEnd": "Geared drive with elastic links (Semenov & Semenova), chain with fixed left end "
                "(eq 13): prescribed rotor motion (phi0, w0, eps0) and drag Mc in, deformations "
                "and drive torque M0 out; exact zero-order-hold steps",
}

#: generated name -> (the four-mass FMUs' name, its description); the texts of the torque model
VARIABLES = {
    'M0': ('M0',
        'Drive torque on the engine rotor (body 0), positive along positive q0. Held constant '
        'over each communication step'),
    'Mc': ('Mc',
        'External torque on the actuating element (body 3) in its own axis; positive along '
        'positive q3 (virtual work, eq 9), so a drag on a forward-turning element is negative; '
        'generalized torque on the motor axis M3 = Mc/i12. Held constant over each communication '
        'step'),
    'q_b0': ('q0',
        'Absolute rotation angle of the engine rotor (body 0) in its own axis (q0 = phi0/i_00)'),
    'q_b1': ('q1',
        'Absolute rotation angle of gear 1, the driving gear (body 1) in its own axis (q1 = '
        'phi1/i_01)'),
    'q_b2': ('q2',
        'Absolute rotation angle of gear 2, the driven gear (body 2) in its own axis (q2 = '
        'phi2/i_02)'),
    'q_b3': ('q3',
        'Absolute rotation angle of the actuating element (body 3) in its own axis (q3 = '
        'phi3/i_03)'),
    'w_b0': ('w0',
        'Absolute angular speed of the engine rotor (body 0) in its own axis'),
    'w_b1': ('w1',
        'Absolute angular speed of gear 1, the driving gear (body 1) in its own axis'),
    'w_b2': ('w2',
        'Absolute angular speed of gear 2, the driven gear (body 2) in its own axis'),
    'w_b3': ('w3',
        'Absolute angular speed of the actuating element (body 3) in its own axis'),
    'phi_b0': ('phi0',
        'Rotation angle of the engine rotor (body 0) reduced to the motor axis, phi0 = i_00 q0 '
        '(eq 1)'),
    'phi_b1': ('phi1',
        'Rotation angle of gear 1, the driving gear (body 1) reduced to the motor axis, phi1 = '
        'i_01 q1 (eq 1)'),
    'phi_b2': ('phi2',
        'Rotation angle of gear 2, the driven gear (body 2) reduced to the motor axis, phi2 = '
        'i_02 q2 (eq 1)'),
    'phi_b3': ('phi3',
        'Rotation angle of the actuating element (body 3) reduced to the motor axis, phi3 = i_03 '
        'q3 (eq 1)'),
    'theta_b1': ('theta1',
        'Deformation coordinate theta1 = phi1 - phi0 of gear 1, the driving gear (body 1), on the'
        ' motor axis (eq 12)'),
    'theta_b2': ('theta2',
        'Deformation coordinate theta2 = phi2 - phi0 of gear 2, the driven gear (body 2), on the '
        'motor axis (eq 12)'),
    'theta_b3': ('theta3',
        'Deformation coordinate theta3 = phi3 - phi0 of the actuating element (body 3), on the '
        'motor axis (eq 12)'),
    'dtheta_b1': ('dtheta1',
        'Deformation rate d(theta1)/dt on the motor axis'),
    'dtheta_b2': ('dtheta2',
        'Deformation rate d(theta2)/dt on the motor axis'),
    'dtheta_b3': ('dtheta3',
        'Deformation rate d(theta3)/dt on the motor axis'),
    'T_l01': ('T01',
        'Load of the shaft rotor - gear 1 (elastic + damping), T01 = c01 (q1 - q0) + b01 (w1 - '
        'w0), i.e. stiffness times the deformation theta01 of eq 2; negative while the rotor '
        'drives the train forward'),
    'F_l12': ('F12',
        'Mesh force of the gear pair 1-2 along the line of action (elastic + damping), F12 = c12 '
        '(rb2 q2 - rb1 q1) + b12 (rb2 w2 - rb1 w1) (deformation theta12 of eq 2); negative while '
        'gear 1 drives gear 2 forward'),
    'T_l23': ('T23',
        'Load of the shaft gear 2 - actuating element (elastic + damping), T23 = c23 (q3 - q2) + '
        'b23 (w3 - w2) (deformation theta23 of eq 2); in static equilibrium T23 = Mc'),
    'err_b3': ('err3',
        'Dynamic error of the actuating element against its program motion, in its own axis: err3'
        ' = q3 - q0/i12 (= theta3/i12)'),
    'err_b3_motor': ('err3_motor',
        'Dynamic error of the actuating element on the motor axis: err3_motor = theta3 = phi3 - '
        'phi0'),
    'J_b0': ('J0',
        'Moment of inertia of the engine rotor (body 0) about its axis; must be > 0'),
    'J_b1': ('J1',
        'Moment of inertia of gear 1 (driving gear, on the motor axis); must be > 0'),
    'J_b2': ('J2',
        'Moment of inertia of gear 2 (driven gear) about its own axis; must be > 0'),
    'J_b3': ('J3',
        'Moment of inertia of the actuating element about its own axis; must be > 0'),
    'c_l01': ('c01',
        'Torsional stiffness of the shaft rotor - gear 1 (link 0-1); must be > 0'),
    'c_l12': ('c12',
        'Mesh stiffness of the gear pair 1-2 along the line of action (link 1-2); must be > 0'),
    'c_l23': ('c23',
        'Torsional stiffness of the shaft gear 2 - actuating element (link 2-3); must be > 0'),
    'b_l01': ('b01',
        'Viscous damping of the shaft rotor - gear 1 (link 0-1); must be >= 0'),
    'b_l12': ('b12',
        'Viscous mesh damping of the gear pair 1-2 along the line of action; must be >= 0'),
    'b_l23': ('b23',
        'Viscous damping of the shaft gear 2 - actuating element (link 2-3); must be >= 0'),
    'rb_in_l12': ('rb1',
        'Base-circle radius of gear 1 (driving); gear ratio i12 = rb2/rb1; must be > 0'),
    'rb_out_l12': ('rb2',
        'Base-circle radius of gear 2 (driven); gear ratio i12 = rb2/rb1; must be > 0'),
    'q_b0_start': ('q0_start',
        'Initial rotor angle q0 = phi0'),
    'w_b0_start': ('w0_start',
        'Initial rotor speed w0'),
    'theta_b1_start': ('theta1_start',
        'Initial deformation theta1 = phi1 - phi0 of gear 1, the driving gear (body 1) relative '
        'to the rotor, on the motor axis'),
    'theta_b2_start': ('theta2_start',
        'Initial deformation theta2 = phi2 - phi0 of gear 2, the driven gear (body 2) relative to'
        ' the rotor, on the motor axis'),
    'theta_b3_start': ('theta3_start',
        'Initial deformation theta3 = phi3 - phi0 of the actuating element (body 3) relative to '
        'the rotor, on the motor axis'),
    'dtheta_b1_start': ('dtheta1_start',
        'Initial deformation rate d(theta1)/dt on the motor axis'),
    'dtheta_b2_start': ('dtheta2_start',
        'Initial deformation rate d(theta2)/dt on the motor axis'),
    'dtheta_b3_start': ('dtheta3_start',
        'Initial deformation rate d(theta3)/dt on the motor axis'),
    'backlash_l12': ('backlash',
        'Total backlash (gap) of the mesh 1-2 along the line of action: no mesh force while |rb2 '
        'q2 - rb1 q1| < backlash/2 (MSL ElastoBacklash); 0: no gap (the linear mesh); must be >= '
        '0'),
    'backlash_l01': ('backlash01',
        'Angular play of the shaft coupling rotor - gear 1 (link 0-1), total; must be >= 0'),
    'backlash_l23': ('backlash23',
        'Angular play of the shaft coupling gear 2 - actuating element (link 2-3), total; must be'
        ' >= 0'),
    'Mf_b3': ('Mf',
        'Coulomb friction torque on the actuating element (body 3) in its own axis, -Mf sign(w3) '
        'while it slides (MSL BearingFriction); must be >= 0 and <= Mst'),
    'bv_b3': ('bv',
        'Viscous bearing friction on the actuating element, -bv w3; must be >= 0'),
    'Mst_b3': ('Mst',
        'Stiction (break-away) torque of the actuating element: while w3 = 0 it holds any torque '
        'up to Mst and breaks away beyond; must be >= Mf'),
    'contact_l12': ('mesh_contact',
        'Mesh 1-2 with backlash, by the deflection delta = rb2 q2 - rb1 q1: -1 on the drive flank'
        ' (delta < -backlash/2, gear 1 drives gear 2 forward; F12 < 0), 0 in the gap, +1 on the '
        'coast flank (delta > backlash/2, gear 2 pushes back, as in braking; F12 > 0); always +1 '
        'without backlash (the linear mesh carries either sign)'),
    'stuck_b3': ('stuck3',
        '1 while the actuating element sticks (w3 = 0, held by friction up to Mst), else 0'),
    'contact_l01': ('contact01',
        'Shaft coupling 0-1 with play: -1 the rotor drives forward (T01 < 0), 0 in the play, +1 '
        'driven back (T01 > 0); always +1 without backlash01'),
    'contact_l23': ('contact23',
        'Shaft coupling 2-3 with play: -1 gear 2 drives forward (T23 < 0), 0 in the play, +1 '
        'driven back (T23 > 0); always +1 without backlash23'),
    'phi0': ('phi0',
        'Prescribed rotor angle phi0(t) = q0(t); enters only the absolute outputs (q, phi)'),
    'w0': ('w0',
        'Prescribed rotor speed d(phi0)/dt; enters only the absolute speed outputs w1..w3'),
    'eps0': ('eps0',
        'Prescribed rotor acceleration d2(phi0)/dt2; drives the deformations (eq 13) and M0. Held'
        ' constant over each communication step'),
}

#: the fixed-end model's texts where they differ from the torque model's
FIXED_END_TEXTS = {
    'M0':
        'Drive torque the prescribed motion needs, M0 = J0 eps0 - b1 dtheta1 - c1 theta1 (eq 13, '
        'second line); direct feedthrough from eps0',
    'w_b1':
        'Absolute angular speed of gear 1, the driving gear (body 1) in its own axis, (w0 + '
        'dtheta1)/i_01 (the rotor speed w0 is the input)',
    'w_b2':
        'Absolute angular speed of gear 2, the driven gear (body 2) in its own axis, (w0 + '
        'dtheta2)/i_02 (the rotor speed w0 is the input)',
    'w_b3':
        'Absolute angular speed of the actuating element (body 3) in its own axis, (w0 + '
        'dtheta3)/i_03 (the rotor speed w0 is the input)',
    'phi_b1':
        'Rotation angle of gear 1, the driving gear (body 1) reduced to the motor axis, phi1 = '
        'phi0 + theta1',
    'phi_b2':
        'Rotation angle of gear 2, the driven gear (body 2) reduced to the motor axis, phi2 = '
        'phi0 + theta2',
    'phi_b3':
        'Rotation angle of the actuating element (body 3) reduced to the motor axis, phi3 = phi0 '
        '+ theta3',
}

#: the link variables in the four-mass FMUs' order (the mesh's first: it came first), generated names
LINK_ORDER = ("backlash_l12", "backlash_l01", "backlash_l23", "Mf_b3", "bv_b3", "Mst_b3",
              "contact_l12", "stuck_b3", "contact_l01", "contact_l23")
#: the links and the friction body as the event log names them
ELEMENTS = ("shaft coupling 0-1", "mesh 1-2", "shaft coupling 2-3")
BODY = "actuating element"
#: the head of the summary line (logInfo at initialization) and the name of the overall ratio
SUMMARY = ("reduced chain ", "i12")
#: the namespace of the GUID (a hash of model name and runtime, no spec digest)
GUID_NAMESPACE = "6c1f0a52-58a4-4b8e-9d0e-2f3c6a1b7d90"
