# A named joint configuration of the arm, as defined in kapvik_description/config/kapvik.yaml.
string name
string description
string[] joint_names
float64[] positions     # rad, one per joint_names entry
