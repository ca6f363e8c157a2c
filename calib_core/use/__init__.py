"""What a calibration is used for: the model file, export, predict, compensate, validate, transfer."""
