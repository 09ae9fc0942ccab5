# ctwin's region request: the pixels of the next stereo frame that the tracker will read, per
# lens the rectangles it is made of (full-frame pixels; what lies between them may be
# anything). header.stamp is the stamp of the last frame the client received (0 before the
# first). A lens with no rectangles asks for its whole frame.
std_msgs/Header header
sensor_msgs/RegionOfInterest[] left
sensor_msgs/RegionOfInterest[] right
