"""Register-level emulators of the ISA cards, plugged in under the ``emulated`` port-I/O backend.

``ls7166``  LS7166 quadrature counter (MCR/ICR/OCCR/QR/OSR, PR, CNTR, OL, byte pointer, 24-bit
            wrap, x1/x2/x4 decoding of a simulated A/B signal) and the PC7166 board of four
``das08``   CIO-DAS08/JR-AO register file (ADC with conversion time and busy bit, mux, DI/DO,
            two 12-bit DACs, individual/simultaneous update) and the linear amplifier
``source``  what they are coupled to: the :class:`~drivers.emulators.source.AxisSource`
            protocol, a small stand-in axis, and the adapter to the simulated ECP 220 plant
``isa``     wiring of the emulators at the drivers' configured addresses
"""
