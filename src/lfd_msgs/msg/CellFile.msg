# A file uploaded with a robot cell (add_robot_cell): a mesh, named as the URDF's
# <mesh filename> names it (package://PKG/PATH, or a relative path), and its bytes.
string name
uint8[] data
