# Raw analog input of the strain-gauge force sensor, after A/D quantization.
#
# header.stamp is the sample time t_k of the loop clock; header.frame_id is the sensor frame
# ("tool"), whose axes are those of the second link (x along the link, y normal to it, in the plane).
# Channel i measures the force along tool axis i. The force encoded is the force that the device
# applies to the operator's hand (the project's sign convention).
std_msgs/Header header

# Channel names, one per channel, e.g. ["fx", "fy"].
string[] channel_names

# Voltage per channel [V], already quantized by the A/D converter.
float64[] voltage

# Raw A/D code per channel [counts], signed two's-complement value of the converter.
int32[] counts

# Full-scale range of the converter [V]: the input range is [-full_scale_v, +full_scale_v].
float64 full_scale_v

# Resolution of the converter [bits].
uint8 resolution_bits
