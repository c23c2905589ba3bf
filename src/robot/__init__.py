"""The robot application (Sec. V): the CoM-height policy and the synthetic drive it is tested on."""
