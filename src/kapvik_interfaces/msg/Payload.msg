# What the tool carries (the sample in the scoop), in the tool frame. Latched on /plant/payload.
std_msgs/Header header
bool attached                 # false: the scoop is empty (the other fields are then ignored)
string name
float64 mass                  # kg
float64[3] center_of_mass     # m, in the tool frame
float64[3] inertia_diagonal   # kg m^2, about the centre of mass, tool-frame axes
