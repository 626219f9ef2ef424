<?xml version="1.0"?>
<!--
  formation-gcs dialect: what standard MAVLink has no message for.
  Travels station <-> formation agent only (ArduPilot drops unknown ids: never rely on an
  autopilot forwarding these). Gains travel by the standard parameter protocol (FORM_*).
  Message ids 36200-36299: a private block that no dialect bundled with pymavlink uses
  (checked at generation: mavgen refuses duplicate ids across includes). Not registered
  with the MAVLink project.
  Regenerate the Python module with:  python -m gcs.protocol.generate
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="FORMATION_STATUS_FLAGS" bitmask="true">
      <description>State bits of a drone's formation guidance.</description>
      <entry value="1" name="FORMATION_STATUS_FLAGS_WINDOW_FULL">
        <description>x_bar averages a full window (else the mean since the start).</description>
      </entry>
      <entry value="2" name="FORMATION_STATUS_FLAGS_STALE_NEIGHBOR">
        <description>At least one neighbour is stale and left out of the consensus.</description>
      </entry>
      <entry value="4" name="FORMATION_STATUS_FLAGS_AMPLITUDE_CAPPED">
        <description>The amplitude law asks more than A_max: the cap applies.</description>
      </entry>
      <entry value="8" name="FORMATION_STATUS_FLAGS_OUTSIDE_OMEGA_B">
        <description>The drone is outside Omega_b (the field points along the normal).</description>
      </entry>
      <entry value="16" name="FORMATION_STATUS_FLAGS_ENGAGED">
        <description>Formation guidance is engaged (the agent commands the vehicle).</description>
      </entry>
      <entry value="32" name="FORMATION_STATUS_FLAGS_ALL_STALE">
        <description>Every neighbour is stale: the amplitude is held.</description>
      </entry>
      <entry value="64" name="FORMATION_STATUS_FLAGS_STOCK_AUTOPILOT">
        <description>The agent flies a stock autopilot (ArduPlane, PX4) through its standard commands.</description>
      </entry>
      <entry value="128" name="FORMATION_STATUS_FLAGS_IN_CONTROL">
        <description>The agent's commands fly the vehicle now: engaged, in GUIDED (or offboard), within the safety limits.</description>
      </entry>
    </enum>
    <enum name="FORMATION_PATH_TYPE">
      <description>Path of an assignment; the meaning of param[0..5] follows the type.</description>
      <entry value="1" name="FORMATION_PATH_TYPE_LINE">
        <description>param: origin east [m], origin north [m], heading [rad] from east CCW.</description>
      </entry>
      <entry value="2" name="FORMATION_PATH_TYPE_ELLIPSE">
        <description>param: centre east [m], centre north [m], semi-axis x' [m], semi-axis y' [m], rotation [rad], direction (+1 CCW, -1 CW).</description>
      </entry>
    </enum>
    <enum name="FORMATION_LAW">
      <description>Consensus law a drone runs.</description>
      <entry value="0" name="FORMATION_LAW_PAPER">
        <description>The published saturated consensus (flown sign).</description>
      </entry>
      <entry value="1" name="FORMATION_LAW_REARMOST">
        <description>Track a distributed estimate of the rearmost drone's x_bar.</description>
      </entry>
      <entry value="2" name="FORMATION_LAW_MEETING">
        <description>Fly the physical bound's plan to one meeting point (guidance.meeting): twelve min/max estimates travel in plan and plan_via.</description>
      </entry>
    </enum>
    <enum name="FORMATION_ASSIGNMENT_RESULT">
      <description>Answer of a drone to an assignment.</description>
      <entry value="0" name="FORMATION_ASSIGNMENT_RESULT_ACCEPTED">
        <description>Applied whole, atomically.</description>
      </entry>
      <entry value="1" name="FORMATION_ASSIGNMENT_RESULT_INVALID">
        <description>Refused: a parameter is out of range; nothing changed.</description>
      </entry>
      <entry value="2" name="FORMATION_ASSIGNMENT_RESULT_OLD_REVISION">
        <description>Refused: older than the revision in force; nothing changed.</description>
      </entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="36210" name="MAV_CMD_FORMATION_ENGAGE" hasLocation="false" isDestination="false">
        <description>Engage or disengage a drone's formation guidance (to its formation agent). Disengaged, it follows its path without oscillating (A decays smoothly to 0) and leaves the consensus; engaged, the consensus sets A again. Answered with COMMAND_ACK.</description>
        <param index="1" label="Engage" minValue="0" maxValue="1" increment="1">1: engage, 0: disengage.</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="36200" name="FORMATION_STATUS">
      <description>Formation guidance state of one drone, drone to station, at 5 Hz or more.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Drone clock at the measurement.</field>
      <field type="uint32_t" name="revision">Config revision in force.</field>
      <field type="double" name="x" units="m">Path parameter (unwrapped arc length).</field>
      <field type="double" name="x_bar" units="m">Window average of x.</field>
      <field type="float" name="x_bar_dot" units="m/s">Rate of x_bar.</field>
      <field type="float" name="phi" units="m">Level-set error.</field>
      <field type="float" name="gamma" units="m">Oscillation gamma = A sin(w t).</field>
      <field type="float" name="amplitude" units="m">Amplitude A.</field>
      <field type="float" name="e" units="m">Consensus input (e_i, or own gap to the rearmost).</field>
      <field type="float" name="x_bar_dot_d" units="m/s">Desired average parametric velocity.</field>
      <field type="double" name="rear" units="m">Rearmost estimate (REARMOST law; NaN otherwise).</field>
      <field type="float" name="rear_rate" units="m/s">Rate carried with the rearmost estimate.</field>
      <field type="float" name="rear_age" units="s">Age of the rearmost estimate.</field>
      <field type="uint8_t" name="rear_via">Neighbour the estimate was taken from (0: own x_bar); a neighbour ignores an estimate that came from itself (split horizon).</field>
      <field type="uint8_t" name="law" enum="FORMATION_LAW">Consensus law.</field>
      <field type="uint8_t" name="flags" enum="FORMATION_STATUS_FLAGS" display="bitmask">State bits.</field>
      <extensions/>
      <field type="float[12]" name="plan">MEETING law: the drone's estimates, in the order front [m], cap speed at the front [m/s], front rate [m/s], rear [m], top speed at the rear [m/s], rear rate [m/s], slowest top speed [m/s], time to meet [s], nearest reachable point [m] and its rate [m/s], farthest reachable point [m] and its rate [m/s]. Positions are relative to x_bar (float32 stays mm-exact far from home). A plan whose slowest top speed is not &gt; 0 is none: the other laws send zeros (MAVLink 2 truncates them), as does a sender whose dialect lacks the extension.</field>
      <field type="uint8_t[12]" name="plan_via">Neighbour each plan entry was taken from (0: the drone's own); a neighbour ignores an entry that came from itself (split horizon).</field>
    </message>
    <message id="36201" name="FORMATION_NEIGHBOR">
      <description>One neighbour's state, station to the one drone that uses it (never broadcast).</description>
      <field type="uint8_t" name="target_system">Drone that uses this value.</field>
      <field type="uint8_t" name="target_component">Its formation agent's component.</field>
      <field type="uint8_t" name="neighbor_sysid">Drone whose state this is.</field>
      <field type="uint32_t" name="revision">Config revision the neighbour reported.</field>
      <field type="uint32_t" name="measured_time_boot_ms" units="ms">Neighbour's clock at the measurement.</field>
      <field type="uint16_t" name="held_ms" units="ms">How long the station held the value before sending.</field>
      <field type="uint16_t" name="transit_ms" units="ms">Station's estimate of the value's time in transit, neighbour to station plus station to this drone (half the TIMESYNC round trips), in drone time.</field>
      <field type="uint64_t" name="sent_time_us" units="us">Station's estimate of the target drone's clock (its time_boot) at sending, from that drone's FORMATION_STATUS stamps; 0 if not known yet. The target measures the value's time in transit in its own clock (arrival minus this), station queueing included; transit_ms is for a target that cannot.</field>
      <field type="double" name="x_bar" units="m">Neighbour's x_bar.</field>
      <field type="float" name="x_bar_dot" units="m/s">Its rate, for extrapolation to now.</field>
      <field type="double" name="rear" units="m">Neighbour's rearmost estimate (NaN if none).</field>
      <field type="float" name="rear_rate" units="m/s">Rate carried with it.</field>
      <field type="float" name="rear_age" units="s">Its age at the measurement.</field>
      <field type="uint8_t" name="rear_via">Neighbour the estimate was taken from (0: its own x_bar).</field>
      <extensions/>
      <field type="float[12]" name="plan">Neighbour's MEETING-law estimates, as FORMATION_STATUS.plan (positions relative to x_bar).</field>
      <field type="uint8_t[12]" name="plan_via">Neighbour each entry was taken from, as FORMATION_STATUS.plan_via.</field>
    </message>
    <message id="36202" name="FORMATION_ASSIGNMENT">
      <description>Path and neighbour set of one drone, station to drone; answered by FORMATION_ASSIGNMENT_ACK and applied atomically.</description>
      <field type="uint8_t" name="target_system">Drone.</field>
      <field type="uint8_t" name="target_component">Its formation agent's component.</field>
      <field type="uint32_t" name="revision">Config revision this assignment belongs to.</field>
      <field type="uint8_t" name="path_type" enum="FORMATION_PATH_TYPE">Path type.</field>
      <field type="float[6]" name="param">Path parameters, by path_type.</field>
      <field type="uint8_t" name="neighbor_count">Number of valid entries in neighbors.</field>
      <field type="uint8_t[32]" name="neighbors">Neighbour sysids (first neighbor_count entries).</field>
    </message>
    <message id="36203" name="FORMATION_ASSIGNMENT_ACK">
      <description>A drone's answer to FORMATION_ASSIGNMENT.</description>
      <field type="uint8_t" name="target_system">Station.</field>
      <field type="uint8_t" name="target_component">Station component.</field>
      <field type="uint32_t" name="revision">Revision answered.</field>
      <field type="uint8_t" name="result" enum="FORMATION_ASSIGNMENT_RESULT">Result.</field>
    </message>
  </messages>
</mavlink>
