# crtk_msgs/msg/OperatingState (collaborative-robotics/crtk_msgs), as ctwin encodes it.
# Standard states include DISABLED, ENABLED, PAUSED and FAULT
std_msgs/Header header
string          state
bool            is_homed
bool            is_busy
