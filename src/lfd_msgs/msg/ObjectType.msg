# Object database key; wire-identical to object_recognition_msgs/ObjectType 0.4.2.
string key
string db
