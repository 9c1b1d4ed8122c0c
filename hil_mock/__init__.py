"""CiA 402 servo drives and a CANopen master on python-can, with faults and a bus model."""
