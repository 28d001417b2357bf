<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ServoDrive" guid="{00000000-0000-0000-0000-000000000000}" description="Servo drive: sampled cascade position (P, Kv) and speed (PI, Kp, Tn) controller with velocity and torque feedforward, one sample of computation delay, zero-order hold and a current lag T_i; inputs the position command and the measured motor angle and speed and load angle, output the rotor torque M0; sampled at Ts inside whatever the communication step" author="torsionchain" version="0.1.0" license="MIT" generationTool="torsionchain 0.1.0 (runtime 000000000000) with PythonFMU 0.7.0" generationDateAndTime="1970-01-01T00:00:00+00:00" variableNamingConvention="structured" numberOfEventIndicators="0">
	<CoSimulation modelIdentifier="ServoDrive" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
		<Unit name="rad/s2">
			<BaseUnit rad="1" s="-2"/>
			<DisplayUnit name="deg/s2" factor="57.29577951308232"/>
		</Unit>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
		<Unit name="kg.m2">
			<BaseUnit kg="1" m="2"/>
		</Unit>
		<Unit name="N.m.s/rad">
			<BaseUnit kg="1" m="2" s="-1" rad="-1"/>
		</Unit>
		<Unit name="s">
			<BaseUnit s="1"/>
			<DisplayUnit name="ms" factor="1000.0"/>
		</Unit>
		<Unit name="1">
			<BaseUnit/>
			<DisplayUnit name="%" factor="100.0"/>
		</Unit>
		<Unit name="1/s">
			<BaseUnit s="-1"/>
		</Unit>
	</UnitDefinitions>
	<LogCategories>
		<Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>
		<Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>
		<Category name="logStatusError" description="Log messages with fmi2Error status."/>
		<Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>
		<Category name="logInfo" description="Informational messages: controller parameters at initialization, runtime package in use."/>
		<Category name="logAll" description="Log all messages."/>
	</LogCategories>
	<DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.000125"/>
	<ModelVariables>
		<ScalarVariable name="phi_ref" valueReference="0" description="Position command (motor axis), held over each step" causality="input" variability="continuous">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="w_ref" valueReference="1" description="Speed command, for the velocity feedforward" causality="input" variability="continuous">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="a_ref" valueReference="2" description="Acceleration command, for the torque feedforward" causality="input" variability="continuous">
			<Real quantity="AngularAcceleration" unit="rad/s2" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="phi0" valueReference="3" description="Measured motor (rotor) angle phi_0, motor axis" causality="input" variability="continuous">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="w0" valueReference="4" description="Measured motor speed phi_0' (the speed loop's feedback)" causality="input" variability="continuous">
			<Real quantity="AngularVelocity" unit="rad/s" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="phiN" valueReference="5" description="Measured angle of the actuating element on the motor axis phi_N (the position feedback when feedback = 1)" causality="input" variability="continuous">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="M0" valueReference="6" description="Rotor torque from the current loop (positive along positive phi_0)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="M_cmd" valueReference="7" description="Torque command held over the current sample (the current loop's input, computed one sample earlier)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="Kv" valueReference="8" description="Position loop gain (w_cmd = Kv (phi_ref - y_p)); &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="1/s" min="0.0" start="50.0"/>
		</ScalarVariable>
		<ScalarVariable name="Kp" valueReference="9" description="Speed loop gain; &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="N.m.s/rad" min="2.2250738585072014e-308" start="600.0"/>
		</ScalarVariable>
		<ScalarVariable name="Tn" valueReference="10" description="Speed integrator time (0: P speed controller); &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="0.0" start="0.02"/>
		</ScalarVariable>
		<ScalarVariable name="ff_velocity" valueReference="11" description="Velocity feedforward (1: the full command speed); &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="1" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="ff_acceleration" valueReference="12" description="Torque feedforward as a fraction of J_tot a_ref; &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="1" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="J_tot" valueReference="13" description="Whole inertia on the motor axis (the torque feedforward's); &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="MomentOfInertia" unit="kg.m2" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="T_i" valueReference="14" description="Current loop lag T_i M0' + M0 = M_cmd (0: ideal); &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="0.0" start="0.0002"/>
		</ScalarVariable>
		<ScalarVariable name="Ts" valueReference="15" description="Controller sample time; &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="2.2250738585072014e-308" start="0.000125"/>
		</ScalarVariable>
		<ScalarVariable name="feedback" valueReference="16" description="Position feedback: 0 = motor angle phi0 (semi-closed loop), 1 = load angle phiN (full closed loop)" causality="parameter" variability="fixed" initial="exact">
			<Integer min="0" max="1" start="0"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="7" dependencies=""/>
			<Unknown index="8" dependencies=""/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="7" dependencies=""/>
			<Unknown index="8" dependencies=""/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
