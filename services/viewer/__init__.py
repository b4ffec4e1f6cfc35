"""The live view: the running stack in the Foxglove app (``eis up --view``)."""
