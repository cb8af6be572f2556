# A graph that uses the `lab_notch` type from the plateflow-notch package (installed, or found
# through its entry point): a 100 Hz signal with a 10 Hz component removed.
name: notch_filtered
rate: 100
inputs:
  u: {shape: [1], unit: rad}
outputs:
  y: {shape: [1], unit: rad}
blocks:
  notch: {type: lab_notch, n: 1, f0: 10, Q: 2}
connections:
  - u -> notch.u
  - notch.y -> y
