# force_sensor: calibration, Butterworth low-pass and rotation of the strain-gauge force sensor.
# Defaults of Wen's thesis: 2nd-order Butterworth at 20 Hz (section 4.6), K = 0.0165 and
# 0.0183 V/lb (section 5.2, here in V/N), zero-load output 0.0903 and 0.0902 V (Table 5.1).
/**:                            # the setup's rate: a later -p sample_rate:=... wins
  ros__parameters:
    sample_rate: 1000.0         # [Hz]
force_sensor:
  ros__parameters:
    cutoff_hz: 20.0             # [Hz], below sample_rate / 2
    filter_order: 2             # [-], 0 = no filtering
    calibration:
      gain_v_per_n: [0.0037093475611452236, 0.004114003658724702]   # [V/N]
      offset_v: [0.0903, 0.0902]                                     # [V]
    calibration_file: ''        # params file written by ~/calibrate, loaded at start
    tare_samples: 500           # [samples] averaged by ~/tare
