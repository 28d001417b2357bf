<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="DCServoMotor" guid="{00000000-0000-0000-0000-000000000000}" description="DC servo motor (armature R, L, kt = ke) with a PI speed controller (optional voltage limit with anti-windup) following a reference speed profile; drives the rotor of the chain: input w0 (rotor speed), output M0 = kt i; exact steps for held inputs" author="torsionchain" version="0.1.0" license="MIT" generationTool="torsionchain 0.1.0 (runtime 000000000000) with PythonFMU 0.7.0" generationDateAndTime="1970-01-01T00:00:00+00:00" variableNamingConvention="structured" numberOfEventIndicators="0">
	<CoSimulation modelIdentifier="DCServoMotor" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
		<Unit name="s">
			<BaseUnit s="1"/>
			<DisplayUnit name="ms" factor="1000.0"/>
		</Unit>
		<Unit name="A">
			<BaseUnit A="1"/>
		</Unit>
		<Unit name="V">
			<BaseUnit kg="1" m="2" s="-3" A="-1"/>
		</Unit>
		<Unit name="Ohm">
			<BaseUnit kg="1" m="2" s="-3" A="-2"/>
		</Unit>
		<Unit name="H">
			<BaseUnit kg="1" m="2" s="-2" A="-2"/>
			<DisplayUnit name="mH" factor="1000.0"/>
		</Unit>
		<Unit name="N.m/A">
			<BaseUnit kg="1" m="2" s="-2" A="-1"/>
		</Unit>
		<Unit name="V.s/rad">
			<BaseUnit kg="1" m="2" s="-2" A="-1" rad="-1"/>
		</Unit>
		<Unit name="V/rad">
			<BaseUnit kg="1" m="2" s="-3" A="-1" rad="-1"/>
		</Unit>
	</UnitDefinitions>
	<LogCategories>
		<Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>
		<Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>
		<Category name="logStatusError" description="Log messages with fmi2Error status."/>
		<Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>
		<Category name="logInfo" description="Informational messages: motor parameters at initialization, runtime package in use."/>
		<Category name="logAll" description="Log all messages."/>
	</LogCategories>
	<DefaultExperiment startTime="0.0" stopTime="8.0" stepSize="0.001"/>
	<ModelVariables>
		<ScalarVariable name="w0" valueReference="0" description="Measured rotor speed w0 (motor axis), from the drive train; held constant over each communication step" causality="input" variability="continuous">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="w_ref" valueReference="1" description="Reference speed, used when profile = 2 (held constant over each communication step)" causality="input" variability="continuous">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="M0" valueReference="2" description="Drive torque on the rotor, M0 = kt i (positive along positive q0)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="i" valueReference="3" description="Armature current" causality="output" variability="continuous" initial="calculated">
			<Real quantity="ElectricCurrent" unit="A"/>
		</ScalarVariable>
		<ScalarVariable name="u" valueReference="4" description="Terminal voltage from the PI controller (limited to +-U_max when U_max &gt; 0)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Voltage" unit="V"/>
		</ScalarVariable>
		<ScalarVariable name="w_set" valueReference="5" description="Reference speed in use" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min"/>
		</ScalarVariable>
		<ScalarVariable name="e" valueReference="6" description="Speed error w_set - w0" causality="output" variability="continuous" initial="calculated">
			<Real quantity="AngularVelocity" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="R" valueReference="7" description="Armature resistance; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Resistance" unit="Ohm" min="2.2250738585072014e-308" start="0.2"/>
		</ScalarVariable>
		<ScalarVariable name="L" valueReference="8" description="Armature inductance; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Inductance" unit="H" min="2.2250738585072014e-308" start="0.002"/>
		</ScalarVariable>
		<ScalarVariable name="kt" valueReference="9" description="Torque constant kt = back-EMF constant ke (N.m/A = V.s/rad); M0 = kt i, back EMF kt w0; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="TorqueConstant" unit="N.m/A" min="2.2250738585072014e-308" start="4.0"/>
		</ScalarVariable>
		<ScalarVariable name="Kp" valueReference="10" description="Proportional gain of the PI speed controller, v = Kp (w_set - w0) + Ki z; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="V.s/rad" min="0.0" start="5.0"/>
		</ScalarVariable>
		<ScalarVariable name="Ki" valueReference="11" description="Integral gain of the PI speed controller (z = integral of the speed error, rad); must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real unit="V/rad" min="0.0" start="50.0"/>
		</ScalarVariable>
		<ScalarVariable name="U_max" valueReference="12" description="Voltage limit |u| &lt;= U_max with anti-windup (integrator frozen while the demand exceeds the limit); 0 = no limit; must be &gt;= 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Voltage" unit="V" min="0.0" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="profile" valueReference="13" description="Reference speed profile: 0 = trapezoid (eps0, tp, tT), 1 = constant (w_const), 2 = the input w_ref" causality="parameter" variability="fixed" initial="exact">
			<Integer min="0" max="2" start="0"/>
		</ScalarVariable>
		<ScalarVariable name="eps0" valueReference="14" description="Trapezoid: acceleration of the run-up 0..tp (the speed then ramps down to 0 at tT)" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularAcceleration" unit="rad/s2" start="10.0"/>
		</ScalarVariable>
		<ScalarVariable name="tp" valueReference="15" description="Trapezoid: end of the run-up; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="2.2250738585072014e-308" start="3.0"/>
		</ScalarVariable>
		<ScalarVariable name="tT" valueReference="16" description="Trapezoid: end of the braking (speed 0); must be &gt; tp" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="2.2250738585072014e-308" start="6.0"/>
		</ScalarVariable>
		<ScalarVariable name="w_const" valueReference="17" description="Constant profile: the reference speed" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="i_start" valueReference="18" description="Initial armature current" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="ElectricCurrent" unit="A" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="z_start" valueReference="19" description="Initial value of the PI integrator state z" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Angle" unit="rad" start="0.0"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="3" dependencies=""/>
			<Unknown index="4" dependencies=""/>
			<Unknown index="5" dependencies="1 2"/>
			<Unknown index="6" dependencies="2"/>
			<Unknown index="7" dependencies="1 2"/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="3" dependencies="10 19"/>
			<Unknown index="4" dependencies="19"/>
			<Unknown index="5" dependencies="1 2 11 12 13 14 15 16 17 18 20"/>
			<Unknown index="6" dependencies="2 14 15 16 17 18"/>
			<Unknown index="7" dependencies="1 2 14 15 16 17 18"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
