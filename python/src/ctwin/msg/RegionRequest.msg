# ctwin's region request: the pixels of the next stereo frame that the tracker will read, per
# lens the rectangles it is made of (full-frame pixels; what lies between them may be
# anything). A lens with no rectangles asks for its whole frame.
# header.stamp is the stamp of the last frame the client received; `first` is true before it
# has received any (the stamp is then 0). The robot answers with its current frame unless the
# client has it already; then the request is for the next one.
std_msgs/Header header
bool first
sensor_msgs/RegionOfInterest[] left
sensor_msgs/RegionOfInterest[] right
