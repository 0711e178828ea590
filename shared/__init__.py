"""What several parts use: robot description, model, protocol, gait maths and file formats."""
