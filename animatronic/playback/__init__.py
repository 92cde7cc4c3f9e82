"""Playing a show: the audio transport and its clock, the frame sender, the player."""
