<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="GearTrainTorque" guid="{00000000-0000-0000-0000-000000000000}" description="Geared drive with elastic links (Semenov &amp; Semenova), free chain (eq 11): rotor, gear pair, actuating element; torque-driven (M0, Mc); exact zero-order-hold steps" author="torsionchain" version="0.1.0" license="MIT" generationTool="torsionchain 0.1.0 (runtime 000000000000) with PythonFMU 0.7.0" generationDateAndTime="1970-01-01T00:00:00+00:00" variableNamingConvention="structured" numberOfEventIndicators="0">
	<CoSimulation modelIdentifier="GearTrainTorque" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
	<UnitDefinitions>
		<Unit name="rad">
			<BaseUnit rad="1"/>
			<DisplayUnit name="deg" factor="57.29577951308232"/>
		</Unit>
		<Unit name="rad/s">
			<BaseUnit rad="1" s="-1"/>
			<DisplayUnit name="rev/min" factor="9.549296585513721"/>
			<DisplayUnit name="deg/s" factor="57.29577951308232"/>
		</Unit>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
		<Unit name="N">
			<BaseUnit kg="1" m="1" s="-2"/>
		</Unit>
		<Unit name="kg.m2">
			<BaseUnit kg="1" m="2"/>
		</Unit>
		<Unit name="N.m/rad">
			<BaseUnit kg="1" m="2" s="-2" rad="-1"/>
		</Unit>
		<Unit name="N/m">
			<BaseUnit kg="1" s="-2"/>
		</Unit>
		<Unit name="N.m.s/rad">
			<BaseUnit kg="1" m="2" s="-1" rad="-1"/>
		</Unit>
		<Unit name="N.s/m">
			<BaseUnit kg="1" s="-1"/>
		</Unit>
		<Unit name="m">
			<BaseUnit m="1"/>
			<DisplayUnit name="mm" factor="1000.0"/>
		</Unit>
	</UnitDefinitions>
	<LogCategories>
		<Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>
		<Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>
		<Category name="logStatusError" description="Log messages with fmi2Error status."/>
		<Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>
		<Category name="logInfo" description="Informational messages: reduced chain at initialization, runtime package in use."/>
		<Category name="logAll" description="Log all messages."/>
	</LogCategories>
	<DefaultExperiment startTime="0.0" stopTime="8.0" stepSize="0.001"/>
	<ModelVariables>
		<ScalarVariable name="M0" valueReference="0" description="Drive torque on the engine rotor (body 0), positive along positive q0. Held constant over each communication step" causality="input" variability="continuous">
			<Real quantity="Torque" unit="N.m" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="Mc" valueReference="1" description="External torque on the actuating element (body 3) in its own axis; positive along positive q3 (virtual work, eq 9), so a drag on a forward-turning element is negative; generalized torque on the motor axis M3 = Mc/i12. Held constant over each communication step" causality="input" variability="continuous">
			<Real quantity="Torque" unit="N.m" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="q0" valueReference="2" description="Absolute rotation angle of the engine rotor (body 0) in its own axis (q0 = phi0/i_00)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad" displayUnit="deg"/>
		</ScalarVariable>
		<ScalarVariable name="q1" valueReference="3" description="Absolute rotation angle of gear 1, the driving gear (body 1) in its own axis (q1 = phi1/i_01)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad" displayUnit="deg"/>
		</ScalarVariable>
		<ScalarVariable name="q2" valueReference="4" description="Absolute rotation angle of gear 2, the driven gear (body 2) in its own axis (q2 = phi2/i_02)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad" displayUnit="deg"/>
		</ScalarVariable>
		<ScalarVariable name="q3" valueReference="5" description="Absolute rotation angle of the actuating element (body 3) in its own axis (q3 = phi3/i_03)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad" displayUnit="deg"/>
		</ScalarVariable>
		<ScalarVariable name="w0" valueReference="6" description="Absolute angular speed of the engine rotor (body 0) in its own axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min"/>
		</ScalarVariable>
		<ScalarVariable name="w1" valueReference="7" description="Absolute angular speed of gear 1, the driving gear (body 1) in its own axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min"/>
		</ScalarVariable>
		<ScalarVariable name="w2" valueReference="8" description="Absolute angular speed of gear 2, the driven gear (body 2) in its own axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min"/>
		</ScalarVariable>
		<ScalarVariable name="w3" valueReference="9" description="Absolute angular speed of the actuating element (body 3) in its own axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min"/>
		</ScalarVariable>
		<ScalarVariable name="phi0" valueReference="10" description="Rotation angle of the engine rotor (body 0) reduced to the motor axis, phi0 = i_00 q0 (eq 1)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="phi1" valueReference="11" description="Rotation angle of gear 1, the driving gear (body 1) reduced to the motor axis, phi1 = i_01 q1 (eq 1)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="phi2" valueReference="12" description="Rotation angle of gear 2, the driven gear (body 2) reduced to the motor axis, phi2 = i_02 q2 (eq 1)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="phi3" valueReference="13" description="Rotation angle of the actuating element (body 3) reduced to the motor axis, phi3 = i_03 q3 (eq 1)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="theta1" valueReference="14" description="Deformation coordinate theta1 = phi1 - phi0 of gear 1, the driving gear (body 1), on the motor axis (eq 12)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="theta2" valueReference="15" description="Deformation coordinate theta2 = phi2 - phi0 of gear 2, the driven gear (body 2), on the motor axis (eq 12)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="theta3" valueReference="16" description="Deformation coordinate theta3 = phi3 - phi0 of the actuating element (body 3), on the motor axis (eq 12)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta1" valueReference="17" description="Deformation rate d(theta1)/dt on the motor axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta2" valueReference="18" description="Deformation rate d(theta2)/dt on the motor axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta3" valueReference="19" description="Deformation rate d(theta3)/dt on the motor axis" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="T01" valueReference="20" description="Load of the shaft rotor - gear 1 (elastic + damping), T01 = c01 (q1 - q0) + b01 (w1 - w0), i.e. stiffness times the deformation theta01 of eq 2; negative while the rotor drives the train forward" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="F12" valueReference="21" description="Mesh force of the gear pair 1-2 along the line of action (elastic + damping), F12 = c12 (rb2 q2 - rb1 q1) + b12 (rb2 w2 - rb1 w1) (deformation theta12 of eq 2); negative while gear 1 drives gear 2 forward" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Force" unit="N"/>
		</ScalarVariable>
		<ScalarVariable name="T23" valueReference="22" description="Load of the shaft gear 2 - actuating element (elastic + damping), T23 = c23 (q3 - q2) + b23 (w3 - w2) (deformation theta23 of eq 2); in static equilibrium T23 = Mc" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="err3" valueReference="23" description="Dynamic error of the actuating element against its program motion, in its own axis: err3 = q3 - q0/i12 (= theta3/i12)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="err3_motor" valueReference="24" description="Dynamic error of the actuating element on the motor axis: err3_motor = theta3 = phi3 - phi0" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Angle" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="J0" valueReference="25" description="Moment of inertia of the engine rotor (body 0) about its axis; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="MomentOfInertia" unit="kg.m2" min="2.2250738585072014e-308" start="0.6"/>
		</ScalarVariable>
		<ScalarVariable name="J1" valueReference="26" description="Moment of inertia of gear 1 (driving gear, on the motor axis); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="MomentOfInertia" unit="kg.m2" min="2.2250738585072014e-308" start="0.0029"/>
		</ScalarVariable>
		<ScalarVariable name="J2" valueReference="27" description="Moment of inertia of gear 2 (driven gear) about its own axis; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="MomentOfInertia" unit="kg.m2" min="2.2250738585072014e-308" start="0.135"/>
		</ScalarVariable>
		<ScalarVariable name="J3" valueReference="28" description="Moment of inertia of the actuating element about its own axis; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="MomentOfInertia" unit="kg.m2" min="2.2250738585072014e-308" start="24.3"/>
		</ScalarVariable>
		<ScalarVariable name="c01" valueReference="29" description="Torsional stiffness of the shaft rotor - gear 1 (link 0-1); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="RotationalSpringConstant" unit="N.m/rad" min="2.2250738585072014e-308" start="800000.0"/>
		</ScalarVariable>
		<ScalarVariable name="c12" valueReference="30" description="Mesh stiffness of the gear pair 1-2 along the line of action (link 1-2); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="TranslationalSpringConstant" unit="N/m" min="2.2250738585072014e-308" start="900000000.0"/>
		</ScalarVariable>
		<ScalarVariable name="c23" valueReference="31" description="Torsional stiffness of the shaft gear 2 - actuating element (link 2-3); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="RotationalSpringConstant" unit="N.m/rad" min="2.2250738585072014e-308" start="10800000.0"/>
		</ScalarVariable>
		<ScalarVariable name="b01" valueReference="32" description="Viscous damping of the shaft rotor - gear 1 (link 0-1); must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="RotationalDampingConstant" unit="N.m.s/rad" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="b12" valueReference="33" description="Viscous mesh damping of the gear pair 1-2 along the line of action; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="TranslationalDampingConstant" unit="N.s/m" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="b23" valueReference="34" description="Viscous damping of the shaft gear 2 - actuating element (link 2-3); must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="RotationalDampingConstant" unit="N.m.s/rad" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="rb1" valueReference="35" description="Base-circle radius of gear 1 (driving); gear ratio i12 = rb2/rb1; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Length" unit="m" min="2.2250738585072014e-308" start="0.04"/>
		</ScalarVariable>
		<ScalarVariable name="rb2" valueReference="36" description="Base-circle radius of gear 2 (driven); gear ratio i12 = rb2/rb1; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Length" unit="m" min="2.2250738585072014e-308" start="0.12"/>
		</ScalarVariable>
		<ScalarVariable name="q0_start" valueReference="37" description="Initial rotor angle q0 = phi0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="w0_start" valueReference="38" description="Initial rotor speed w0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="theta1_start" valueReference="39" description="Initial deformation theta1 = phi1 - phi0 of gear 1, the driving gear (body 1) relative to the rotor, on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="theta2_start" valueReference="40" description="Initial deformation theta2 = phi2 - phi0 of gear 2, the driven gear (body 2) relative to the rotor, on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="theta3_start" valueReference="41" description="Initial deformation theta3 = phi3 - phi0 of the actuating element (body 3) relative to the rotor, on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta1_start" valueReference="42" description="Initial deformation rate d(theta1)/dt on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta2_start" valueReference="43" description="Initial deformation rate d(theta2)/dt on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="dtheta3_start" valueReference="44" description="Initial deformation rate d(theta3)/dt on the motor axis" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="backlash" valueReference="45" description="Total backlash (gap) of the mesh 1-2 along the line of action: no mesh force while |rb2 q2 - rb1 q1| &lt; backlash/2 (MSL ElastoBacklash); 0: no gap (the linear mesh); must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Length" unit="m" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="backlash01" valueReference="46" description="Angular play of the shaft coupling rotor - gear 1 (link 0-1), total; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="backlash23" valueReference="47" description="Angular play of the shaft coupling gear 2 - actuating element (link 2-3), total; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="Mf" valueReference="48" description="Coulomb friction torque on the actuating element (body 3) in its own axis, -Mf sign(w3) while it slides (MSL BearingFriction); must be &gt;= 0 and &lt;= Mst" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Torque" unit="N.m" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="bv" valueReference="49" description="Viscous bearing friction on the actuating element, -bv w3; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="RotationalDampingConstant" unit="N.m.s/rad" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="Mst" valueReference="50" description="Stiction (break-away) torque of the actuating element: while w3 = 0 it holds any torque up to Mst and breaks away beyond; must be &gt;= Mf" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Torque" unit="N.m" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="mesh_contact" valueReference="51" description="Mesh 1-2 with backlash, by the deflection delta = rb2 q2 - rb1 q1: -1 on the drive flank (delta &lt; -backlash/2, gear 1 drives gear 2 forward; F12 &lt; 0), 0 in the gap, +1 on the coast flank (delta &gt; backlash/2, gear 2 pushes back, as in braking; F12 &gt; 0); always +1 without backlash (the linear mesh carries either sign)" causality="output" variability="discrete" initial="calculated">
			<Integer min="-1" max="1"/>
		</ScalarVariable>
		<ScalarVariable name="stuck3" valueReference="52" description="1 while the actuating element sticks (w3 = 0, held by friction up to Mst), else 0" causality="output" variability="discrete" initial="calculated">
			<Integer min="0" max="1"/>
		</ScalarVariable>
		<ScalarVariable name="contact01" valueReference="53" description="Shaft coupling 0-1 with play: -1 the rotor drives forward (T01 &lt; 0), 0 in the play, +1 driven back (T01 &gt; 0); always +1 without backlash01" causality="output" variability="discrete" initial="calculated">
			<Integer min="-1" max="1"/>
		</ScalarVariable>
		<ScalarVariable name="contact23" valueReference="54" description="Shaft coupling 2-3 with play: -1 gear 2 drives forward (T23 &lt; 0), 0 in the play, +1 driven back (T23 &gt; 0); always +1 without backlash23" causality="output" variability="discrete" initial="calculated">
			<Integer min="-1" max="1"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="3" dependencies=""/>
			<Unknown index="4" dependencies=""/>
			<Unknown index="5" dependencies=""/>
			<Unknown index="6" dependencies=""/>
			<Unknown index="7" dependencies=""/>
			<Unknown index="8" dependencies=""/>
			<Unknown index="9" dependencies=""/>
			<Unknown index="10" dependencies=""/>
			<Unknown index="11" dependencies=""/>
			<Unknown index="12" dependencies=""/>
			<Unknown index="13" dependencies=""/>
			<Unknown index="14" dependencies=""/>
			<Unknown index="15" dependencies=""/>
			<Unknown index="16" dependencies=""/>
			<Unknown index="17" dependencies=""/>
			<Unknown index="18" dependencies=""/>
			<Unknown index="19" dependencies=""/>
			<Unknown index="20" dependencies=""/>
			<Unknown index="21" dependencies=""/>
			<Unknown index="22" dependencies=""/>
			<Unknown index="23" dependencies=""/>
			<Unknown index="24" dependencies=""/>
			<Unknown index="25" dependencies=""/>
			<Unknown index="52" dependencies=""/>
			<Unknown index="53" dependencies=""/>
			<Unknown index="54" dependencies=""/>
			<Unknown index="55" dependencies=""/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="3" dependencies="38"/>
			<Unknown index="4" dependencies="38 40"/>
			<Unknown index="5" dependencies="36 37 38 41"/>
			<Unknown index="6" dependencies="36 37 38 42"/>
			<Unknown index="7" dependencies="39"/>
			<Unknown index="8" dependencies="39 43"/>
			<Unknown index="9" dependencies="36 37 39 44"/>
			<Unknown index="10" dependencies="36 37 39 45"/>
			<Unknown index="11" dependencies="38"/>
			<Unknown index="12" dependencies="38 40"/>
			<Unknown index="13" dependencies="38 41"/>
			<Unknown index="14" dependencies="38 42"/>
			<Unknown index="15" dependencies="40"/>
			<Unknown index="16" dependencies="41"/>
			<Unknown index="17" dependencies="42"/>
			<Unknown index="18" dependencies="43"/>
			<Unknown index="19" dependencies="44"/>
			<Unknown index="20" dependencies="45"/>
			<Unknown index="21" dependencies="30 33 40 43 47"/>
			<Unknown index="22" dependencies="31 34 36 40 41 43 44 46"/>
			<Unknown index="23" dependencies="32 35 36 37 41 42 44 45 48"/>
			<Unknown index="24" dependencies="36 37 42"/>
			<Unknown index="25" dependencies="42"/>
			<Unknown index="52" dependencies="1 2 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51"/>
			<Unknown index="53" dependencies="1 2 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51"/>
			<Unknown index="54" dependencies="1 2 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51"/>
			<Unknown index="55" dependencies="1 2 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
