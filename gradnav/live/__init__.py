"""The live navigator: the smoothed fit as a recursive filter, answering on a bus.

=======================  ===========================================================
module                   what
=======================  ===========================================================
:mod:`.online`           :class:`~gradnav.live.online.OnlineNavigator`: an answer at
                         every sample, memory constant in the record's length
:mod:`.navigate`         :class:`~gradnav.live.navigate.BusNavigator`: readings' frames
                         in, the answer's frames out (``gradnav navigate``)
=======================  ===========================================================
"""
