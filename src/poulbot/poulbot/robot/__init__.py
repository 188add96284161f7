"""The real robot: ASEBA messages (codec, stream decoder, event table), the serial link, wheel speeds."""
