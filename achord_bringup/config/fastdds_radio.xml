<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for robots whose DDS traffic (time-sensitive topics) crosses the radio.
  Every writer publishes asynchronously through one flow controller, so plain DDS traffic
  can never take more than its share of the link; reliable data goes through the Data
  Reporter and MM bridge, which pace themselves.

  Use:  export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_radio.xml
  Tune: max_bytes_per_period / period_ms = allowed bytes per second (here 250 kB/s = 2 Mbit/s).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="achord_radio_participant" is_default_profile="true">
      <rtps>
        <flow_controller_descriptor_list>
          <flow_controller_descriptor>
            <name>achord_radio_limit</name>
            <scheduler>FIFO</scheduler>
            <max_bytes_per_period>25000</max_bytes_per_period>
            <period_ms>100</period_ms>
          </flow_controller_descriptor>
        </flow_controller_descriptor_list>
      </rtps>
    </participant>
    <data_writer profile_name="achord_radio_writer" is_default_profile="true">
      <qos>
        <publishMode>
          <kind>ASYNCHRONOUS</kind>
          <flow_controller_name>achord_radio_limit</flow_controller_name>
        </publishMode>
      </qos>
    </data_writer>
  </profiles>
</dds>
