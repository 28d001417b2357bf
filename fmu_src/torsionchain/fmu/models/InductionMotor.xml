<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="InductionMotor" guid="{00000000-0000-0000-0000-000000000000}" description="Induction motor, mechanical characteristic by the Kloss curve M_st = 2 M_k/(s/s_k + s_k/s) with an electromagnetic lag T_e M' + M = M_st; input w0 (rotor speed, motor axis), output M0; exact steps for a held speed" author="torsionchain" version="0.1.0" license="MIT" generationTool="torsionchain 0.1.0 (runtime 000000000000) with PythonFMU 0.7.0" generationDateAndTime="1970-01-01T00:00:00+00:00" variableNamingConvention="structured" numberOfEventIndicators="0">
	<CoSimulation modelIdentifier="InductionMotor" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
	<UnitDefinitions>
		<Unit name="rad/s">
			<BaseUnit rad="1" s="-1"/>
			<DisplayUnit name="rev/min" factor="9.549296585513721"/>
			<DisplayUnit name="deg/s" factor="57.29577951308232"/>
		</Unit>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
		<Unit name="s">
			<BaseUnit s="1"/>
			<DisplayUnit name="ms" factor="1000.0"/>
		</Unit>
		<Unit name="1">
			<BaseUnit/>
			<DisplayUnit name="%" factor="100.0"/>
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
	<DefaultExperiment startTime="0.0" stopTime="4.0" stepSize="0.001"/>
	<ModelVariables>
		<ScalarVariable name="w0" valueReference="0" description="Measured rotor speed w0 (motor axis), from the drive train; held constant over each communication step" causality="input" variability="continuous">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min" start="0.0"/>
		</ScalarVariable>
		<ScalarVariable name="M0" valueReference="1" description="Drive torque on the rotor (the lagged Kloss torque M; positive along positive q0)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="s" valueReference="2" description="Slip s = (w_sync - w0)/w_sync (s &lt; 0: generator region, braking torque)" causality="output" variability="continuous" initial="calculated">
			<Real unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="M_st" valueReference="3" description="Static Kloss torque at the current speed, 2 M_k/(s/s_k + s_k/s) (0 at s = 0)" causality="output" variability="continuous" initial="calculated">
			<Real quantity="Torque" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="M_k" valueReference="4" description="Breakdown (pull-out) torque of the Kloss curve; must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Torque" unit="N.m" min="2.2250738585072014e-308" start="400.0"/>
		</ScalarVariable>
		<ScalarVariable name="s_k" valueReference="5" description="Breakdown slip of the Kloss curve; must be in (0, 1)" causality="parameter" variability="fixed" initial="exact">
			<Real unit="1" min="2.2250738585072014e-308" max="1.0" start="0.15"/>
		</ScalarVariable>
		<ScalarVariable name="w_sync" valueReference="6" description="Synchronous speed in the motor axis (2 pi f / pole pairs); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="AngularVelocity" unit="rad/s" displayUnit="rev/min" min="2.2250738585072014e-308" start="157.07963267948966"/>
		</ScalarVariable>
		<ScalarVariable name="T_e" valueReference="7" description="Electromagnetic time constant, T_e dM/dt + M = M_st(w0); must be &gt; 0" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Time" unit="s" min="2.2250738585072014e-308" start="0.01"/>
		</ScalarVariable>
		<ScalarVariable name="M_start" valueReference="8" description="Initial torque M at the start time" causality="parameter" variability="fixed" initial="exact">
			<Real quantity="Torque" unit="N.m" start="0.0"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="2" dependencies=""/>
			<Unknown index="3" dependencies="1"/>
			<Unknown index="4" dependencies="1"/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="2" dependencies="9"/>
			<Unknown index="3" dependencies="1 7"/>
			<Unknown index="4" dependencies="1 5 6 7"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
