"""CiA 402 servo drives and a CANopen master on python-can's virtual bus, with fault injection and a bus-load model."""
