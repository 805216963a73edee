# @package _global_
# python -m pignn.train +experiment=ablation_frame   (the learned model without event kinematics)
# One impulse per contact-graph edge for the whole frame, from the state at its start (kinematics=frame):
# the contact graph and the pair frame stay structure, but contacts that chain inside the frame are not
# resolved in time order. The impulse is in polar form in units of each pair's |dv| (model/decoders.py);
# this was the learned recipe before the event loop, and pignn/pretrained/learned.ckpt is its 50-epoch run.
name: ablation_frame
model:
  kinematics: frame
  impulse_form: polar
  impulse_scale: pair
loss:
  energy: 1.0              # compliance is limited by the energy error of each learned impulse
